"""ROS 2 over Zenoh (rmw_zenoh's wire format) for a running Pliant
namespace: :mod:`.cdr` (the messages), :mod:`.rmw` (keys, liveliness
tokens, attachments), :mod:`.bridge` (the node ``pliant ros2`` runs)."""
