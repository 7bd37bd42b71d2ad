# The workspace on the official ROS 2 Jazzy image, built with colcon so that
#   docker run --rm -it subgoal ros2 run omni_robot_sim sim
#   docker run --rm -it subgoal ros2 launch subgoal_planner experiment.launch.py library:=/ws/libraries/field3.npz
# start the nodes as on any ROS 2 install. Build from the repository root:
#   docker build -f docker/Dockerfile -t subgoal .
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    PIP_BREAK_SYSTEM_PACKAGES=1

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib python3-opencv \
        ros-jazzy-rosbag2 ros-jazzy-rosbag2-storage-mcap ros-jazzy-launch-ros \
        ros-jazzy-common-interfaces \
    && rm -rf /var/lib/apt/lists/*

# what Ubuntu does not package (same pins as requirements.txt)
RUN pip3 install --no-cache-dir numba==0.68.1 pybullet==3.2.7 rosbags==0.11.9 mcap==1.6.0 \
        mcap-ros2-support==0.6.0 zxing-cpp==3.1.1 segno==1.6.6 tqdm==4.70.1

WORKDIR /ws
COPY ros_ws/src src
COPY config /ws/config
RUN source /opt/ros/jazzy/setup.bash && colcon build --event-handlers console_cohesion+ \
    && echo 'source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash' >> /root/.bashrc

ENV FASTRTPS_DEFAULT_PROFILES_FILE=/ws/config/fastdds_localhost.xml
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "subgoal_planner", "experiment.launch.py"]
