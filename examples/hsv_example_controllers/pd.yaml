# example_pd and its own gains (hsv_example_controllers/pd.py: PDController.PARAMETERS), over hsv_ros's
# defaults: hsv sil --params examples/hsv_example_controllers/pd.yaml
hsv_controller_node:
  ros__parameters:
    controller: example_pd
    pd_k_V: 0.1        # beta per m/s of velocity error
    pd_k_I: 0.01       # beta per m of its integral
    pd_k_gamma: 8.0    # pitch command per rad of flight-path error
    pd_k_theta: 8.0    # elevator rad per rad of pitch error
    pd_k_Q: 4.0        # elevator rad per rad/s of pitch rate
