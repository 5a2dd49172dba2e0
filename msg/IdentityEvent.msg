# The kind of one identity-table change and the identities it concerns; the
# IdentityTable carries these parallel to its events' text.

uint16 OTHER=0         # none of the kinds below
uint16 CREATED=1       # ids: the new identity
uint16 RETIRED=2       # ids: the identity, unseen too long
uint16 DISSOLVED=3     # ids: the identity, retired because its views kept disagreeing
uint16 RESTORED=4      # ids: the retired identity given back to an animal that reappeared
uint16 AMBIGUOUS=5     # ids: the identity given back first, then the others that fit about as well
uint16 BOUND=6         # ids: the identity a camera's track was bound to
uint16 UNBOUND=7       # ids: the identity a camera's track was unbound from (a switch, a retirement)
uint16 RESET=8         # ids: none; every identity ended (a source restart, a new calibration)
uint16 WORLD_FRAME=9   # ids: none; the world frame's up axis and floor became known

uint16 code
int64[] ids
