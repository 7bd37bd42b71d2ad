# One object perception has recognized by its QR code: its estimated pose and what the code says.
# header.frame_id: map; header.stamp: the latest sighting fused into the pose (zero: not given).
# Poses are planar: z 0, orientation a rotation about z.

std_msgs/Header header
string id                       # 1-32 letters, digits, '_' or '-'
geometry_msgs/Pose pose         # the object frame in map (its centre on the floor)
geometry_msgs/Vector3 size      # m: x, y its extent along its own axes; z its height (0: unknown)
geometry_msgs/Pose goal         # its goal configuration in map, as its code says
geometry_msgs/Pose holding      # the robot pose in the object frame when lifting it
uint8[] faces                   # the face numbers whose code was read so far, sorted
uint32 sightings                # code sightings fused into the pose
