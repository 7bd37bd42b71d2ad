# rosdep keys our package.xml files use that rosdistro's rosdep/python.yaml does not have (or, numba,
# maps to an apt package Ubuntu 24.04 does not have: python3-numba): each installs from PyPI. A source list line makes rosdep read this file (the Dockerfile does this):
#   echo "yaml file:///ws/rosdep.yaml" > /etc/ros/rosdep/sources.list.d/50-subgoal.list && rosdep update
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-dask-distributed-pip:
  debian:
    pip:
      packages: [dask, distributed, bokeh]
  ubuntu:
    pip:
      packages: [dask, distributed, bokeh]
python3-numba-pip:
  debian:
    pip:
      packages: [numba]
  ubuntu:
    pip:
      packages: [numba]
