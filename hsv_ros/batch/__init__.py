"""The batch engine: many runs of the closed loop stepped together as numpy arrays (no ROS).

A second implementation of the equations of :mod:`hsv_ros.plant`,
:mod:`hsv_ros.reference` and :mod:`hsv_ros.control`, written in the scalar
code's operation order so that every ``+ - * /`` gives the same bits; only
numpy's ``exp`` and ``arctan`` and the scalar code's BLAS dot products may round
differently (by an ulp). ``tests/test_batch.py`` holds the two engines to 1e-9.
"""
