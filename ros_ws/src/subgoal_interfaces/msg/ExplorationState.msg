# The explorer's state (latched).

uint8 STATE_WAITING = 0         # not driving: waiting for the map, the pose or the executive
uint8 STATE_EXPLORING = 1       # following the exploration tour
uint8 STATE_APPROACHING = 2     # going to look at a reflector candidate
uint8 STATE_RETURNING = 3       # the tour is done: driving back to the start
uint8 STATE_DONE = 4            # field covered and back at the start

std_msgs/Header header
uint8 state
float32 coverage                # 0..1, the share of the free field sensed
uint32 next_waypoint            # the tour's next waypoint
uint32 waypoint_count           # the tour's length
bool has_candidate
geometry_msgs/Point candidate   # the candidate approached (map), when has_candidate
