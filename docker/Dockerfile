# The product on the official ROS 2 Jazzy image (Ubuntu 24.04, Python 3.12), any scenario:
#   docker build -f docker/Dockerfile -t subgoal .                      (from the repository root)
#   docker run --rm -it subgoal                                          (subgoal-demo on field3)
#   docker run --rm -it subgoal subgoal-demo --scenario paper3 --real-time-factor 4
#   docker run --rm -it -p 127.0.0.1:8765:8765 subgoal subgoal-demo --foxglove 8765 --foxglove-host 0.0.0.0
#   docker run --rm -it subgoal ros2 launch subgoal_bringup experiment.launch.py scenario:=paper3
#   docker run --rm -it -v "$PWD/runs:/subgoal/runs" -v subgoal-libraries:/subgoal/libraries subgoal
# (runs/ and the libraries built on first use kept outside the container; docs/ros.md).
# Dependencies come from the package.xml files through `rosdep install --from-paths src`; the keys
# rosdistro does not have are in ros_ws/rosdep.yaml (pip).
#
# pybullet: 3.2.7 publishes wheels only up to Python 3.11, and this base is Python 3.12, so pip builds
# it from its source distribution (C++; build-essential, ~7 min on 2 cores, once per image). It is
# installed pinned before rosdep runs, so rosdep's python3-pybullet-pip key finds it installed; numpy
# (apt) comes first, or pybullet builds without numpy support and its camera images come back as lists.
# numba: Ubuntu 24.04 has no python3-numba, so our key python3-numba-pip (ros_ws/rosdep.yaml) takes it
# from PyPI (numba accepts noble's numpy 1.26).
# docker/check_base.sh runs these base steps on an Ubuntu 24.04 root made by debootstrap, without
# Docker (docs/ros.md says what it showed).
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-c"]
ENV DEBIAN_FRONTEND=noninteractive \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    PIP_BREAK_SYSTEM_PACKAGES=1 \
    PIP_NO_CACHE_DIR=1

RUN apt-get update && apt-get install -y --no-install-recommends build-essential python3-dev python3-pip python3-numpy \
    && rm -rf /var/lib/apt/lists/*

# pybullet from its sdist (see above), the version requirements.txt pins
RUN pip3 install pybullet==3.2.7

WORKDIR /subgoal
# subgoal-demo finds its repository by tools/ros_domain.py next to ros_ws/ (SUBGOAL_REPO says where)
COPY ros_ws/rosdep.yaml ros_ws/rosdep.yaml
RUN echo "yaml file:///subgoal/ros_ws/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-subgoal.list \
    && rosdep update --rosdistro jazzy
COPY ros_ws/src ros_ws/src
RUN apt-get update \
    && rosdep install --from-paths ros_ws/src --ignore-src -y --rosdistro jazzy \
    && rm -rf /var/lib/apt/lists/*
COPY tools/ros_domain.py tools/with_domain.py tools/
COPY config config
RUN source /opt/ros/jazzy/setup.bash && cd ros_ws && colcon build --event-handlers console_cohesion+ \
    && echo 'source /opt/ros/jazzy/setup.bash && source /subgoal/ros_ws/install/setup.bash' >> /root/.bashrc

ENV SUBGOAL_REPO=/subgoal \
    FASTRTPS_DEFAULT_PROFILES_FILE=/subgoal/config/fastdds_localhost.xml
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["subgoal-demo", "--scenario", "field3"]
