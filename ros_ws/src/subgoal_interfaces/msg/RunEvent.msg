# One event of a run: a milestone of the executive or the explorer (reliable, transient local).
# `kind` says which; the fields a kind uses are listed with it, the others keep their defaults.

uint8 KIND_DISCOVERED = 0           # object_id, pose, recognized: an object was recognized
uint8 KIND_SELECTED = 1             # goal_set, selection, series, index, distance, remaining
uint8 KIND_TASK_STARTED = 2         # task
uint8 KIND_TASK_DONE = 3            # task (object_id, to_pose), ok, message
uint8 KIND_INTERRUPTED = 4          # object_id, message (the reason), has_pose + pose (where it was set down)
uint8 KIND_FINISHED = 5             # all_at_goal
uint8 KIND_EXPLORATION_STARTED = 6  # coverage: the first explorer state other than waiting
uint8 KIND_RETURNING = 7            # coverage: the tour is done
uint8 KIND_RETURNED = 8             # coverage: each change into done

uint8 SELECTION_LIBRARY = 0         # a series of the library
uint8 SELECTION_DIRECT = 1          # straight to the goals (no series needed)

std_msgs/Header header              # stamp: when it happened (simulated time); frame map
uint8 kind
string object_id
geometry_msgs/Pose pose
bool has_pose
string[] recognized
string[] goal_set
uint8 selection
int32 series -1
int32 index -1
float64 distance                    # the selected intermediate goal's distance to the perceived state
int32 remaining -1                  # intermediate goals left in the series
Task task
bool ok
string message
bool all_at_goal
float32 coverage                    # 0..1
