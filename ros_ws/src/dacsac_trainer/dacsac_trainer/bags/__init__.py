"""rosbag2 (MCAP) bags of the dacsac graph: recording, reading back into transitions, offline training.

- ``types``: the typestore (ROS 2 Jazzy + dacsac_interfaces) and the default topic table;
- ``writer``: :class:`~dacsac_trainer.bags.writer.BagWriter`, rosbags' rosbag2 writer with MCAP storage,
  size splits, optional zstd chunk compression and chunks flushed often enough that a killed recorder
  loses at most the last ``chunk_interval_s``;
- ``recorder``: the ``bag_recorder`` node (raw subscriptions, no decode) and ``dacsac record``;
- ``reader``: tolerant reading (a truncated file is read up to its last whole chunk) and the rebuilding
  of episodes and transitions, for bags of this stack and for real-drone bags without ``step_info``;
- ``tools``: ``dacsac bag info | reindex | export``; ``minari_export``: ``export --format minari`` (a
  local Minari dataset); ``collect``: ``dacsac collect``;
  ``offline``: ``dacsac train-offline``; ``bench``: ``dacsac bench bags``.
"""
