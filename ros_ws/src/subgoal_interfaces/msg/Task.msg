# One transfer of the executive: carry an object from one pose to another (map frame).

uint8 PURPOSE_GOAL = 0          # to its goal
uint8 PURPOSE_INTERMEDIATE = 1  # to its pose in the current intermediate goal of the series
uint8 PURPOSE_TEMPORARY = 2     # out of the way, to a temporary place that blocks nothing

string object_id                # the object carried; "" = no task
geometry_msgs/Pose from_pose    # where it stands when the task starts
geometry_msgs/Pose to_pose      # where it is set down
uint8 purpose
