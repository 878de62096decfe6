"""rosbag2-compatible MCAP files: write, read, inspect and recover them.

A file written here is what ``ros2 bag record -s mcap`` (Jazzy) writes for the
same messages, so ``ros2 bag info/play``, rosbags and the mcap tools read it:

- header profile ``ros2``; one schema per type, named ``pkg/msg/Type``, encoding
  ``ros2msg``, data = :func:`schema_text` (rosbag2_cpp's
  ``LocalMessageDefinitionSource::get_full_text``);
- one channel per topic, ``message_encoding`` ``cdr``, metadata
  ``offered_qos_profiles`` (:func:`qos_yaml`, metadata version 9: policies as
  strings) and ``topic_type_hash`` (``RIHS01_...``);
- a metadata record ``rosbag2`` with ``serialized_metadata``, the bag metadata YAML
  (version 9, ``ros_distro: jazzy``), written on :meth:`BagWriter.close`, plus any
  records the caller adds (how the run was made);
- chunk and message indexes and statistics in the summary.

Durability. Messages are collected in a chunk in memory; a full chunk is
compressed and written to the file at once (the file object is flushed after
every write call, so a completed chunk is in the kernel, not in a Python buffer).
A writer killed with SIGKILL therefore leaves a file whose completed chunks are
intact but which has no summary and no footer: readers that seek to the footer
(rosbags, :class:`BagReader`, ``ros2 bag``) refuse it. At most the chunk being
filled (``chunk_size`` bytes of messages) is lost. Metadata records are written
straight to the file when added.

Recovery. The ``mcap`` package's non-seeking reader reads such a file record by
record, but it cannot tell a cut-off record from a whole one (a short read is not
an error for it: a truncated uncompressed chunk or message comes back shorter,
and yielding in log-time order loses everything read before the error). So
:func:`recover` walks the record framing itself, keeps only records that lie
wholly in the file, checks every chunk's CRC, stops at the first record that is
cut off or corrupt, and rewrites what it read into a complete file::

    from hsv_ros.ros.bag import recover
    recover('killed.mcap', 'recovered.mcap')   # -> number of messages saved

The result holds every message of every completed chunk and every metadata
record, with a fresh summary and ``rosbag2`` record.
"""
from hsv_ros.ros.bag.errors import BagError
from hsv_ros.ros.bag.info import info_text
from hsv_ros.ros.bag.metadata import dump_yaml, qos_dict, qos_yaml
from hsv_ros.ros.bag.reader import BagMessage, BagReader, TopicInfo
from hsv_ros.ros.bag.recovery import recover
from hsv_ros.ros.bag.schema import schema_text, type_hash
from hsv_ros.ros.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter

__all__ = ['DEFAULT_CHUNK_SIZE', 'BagError', 'BagMessage', 'BagReader', 'BagWriter', 'TopicInfo',
           'dump_yaml', 'info_text', 'qos_dict', 'qos_yaml', 'recover', 'schema_text', 'type_hash']
