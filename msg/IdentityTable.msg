# The current identity table: which per-camera track belongs to which global
# identity. Published (latched, transient_local) whenever a binding changes.

# stamp = the frame set at which the table changed; frame_id = world frame.
std_msgs/Header header

string[] camera_names
IdentityBinding[] identities

# Human-readable reason for the latest change, e.g. "bound cam2:17 to id 3",
# "unbound cam1:5 from id 2 (switch detected)", "new id 11 (late entry)".
string[] events

# Parallel to events: each one's kind (IdentityEvent.code) and identities, so a
# program tells a reset from a retirement without reading the text.
IdentityEvent[] event_codes
