# The driver's state for the goal it was given last (latched).

uint8 STATE_IDLE = 0            # no goal yet
uint8 STATE_ACTIVE = 1          # planning or following a path
uint8 STATE_REACHED = 2
uint8 STATE_BLOCKED = 3         # no path, or the path stays blocked
uint8 STATE_ABORTED = 4         # cancelled or pre-empted
uint8 STATE_REFUSED = 5         # the goal is not a pose the robot can take (e.g. in a wall)

std_msgs/Header header
builtin_interfaces/Time goal_stamp  # the stamp of the goal this state is about
uint8 state
float32 remaining_distance      # m along the planned path; -1: unknown
string message
string carrying                 # id of the object on the lift; "": none
