"""Raw sessions in MCAP with ROS 2 message types: schemas, writer, fast reader, tables."""

#: The metadata record that opens every hri recording: subject, protocol, source, layout...
SESSION_METADATA = "hri.session"
#: The metadata record the writer adds at close: the first and last device stamp of the sites'
#: frames (``start_ns``, ``stop_ns``), so that ``hri recordings ls`` needs no message.
EXTENT_METADATA = "hri.extent"
