# The executive's state: what it does and what it knows (latched).

uint8 STATE_IDLE = 0            # nothing to carry now: the explorer may drive
uint8 STATE_BUSY = 1            # carrying out a series

std_msgs/Header header
uint8 state
bool all_at_goal                # every recognized object is at its goal (nothing to do)
string[] recognized             # ids of the objects recognized so far
string[] goal_set               # ids of the goal set of the selected series; empty: none selected
int32 series                    # index of the selected series in the library; -1: none
int32 index                     # intermediate goal of that series being worked on; -1: none
Task task                       # the current transfer; task.object_id "" when none
string carrying                 # id of the object on the lift; "": none
