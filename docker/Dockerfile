# heli on the official ROS 2 Jazzy image (Ubuntu 24.04, Python 3.12, ROS from apt).
# Untested: no Docker engine runs on the development machine; see docker/README.md.
# Build from the repository root:  docker build -f docker/Dockerfile -t heli .
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      python3-numpy python3-scipy python3-matplotlib python3-yaml python3-pytest python3-pip \
 && rm -rf /var/lib/apt/lists/*

# Bag tools are not packaged by Ubuntu: pip, with the versions of requirements.lock (the one place
# versions are pinned; their dependencies too, except numpy, which stays apt's build for scipy).
COPY requirements.lock /tmp/heli/requirements.lock
RUN pins="$(grep -E '^(rosbags|mcap|mcap-ros2-support|apsw|backports\.zstd|lz4|ruamel\.yaml|zstandard)==' \
              /tmp/heli/requirements.lock)" \
 && test "$(wc -l <<<"$pins")" -eq 8 \
 && pip3 install --no-cache-dir --break-system-packages $pins \
 && rm -rf /tmp/heli

WORKDIR /opt/heli/ros2_ws
COPY ros2_ws/src src
# Apt's ROS has correct CMake exports: the venv-only workaround (ros2_ws/cmake) is not needed here.
RUN source /opt/ros/jazzy/setup.bash \
 && colcon build --base-paths src --cmake-args -DBUILD_TESTING=OFF \
 && rm -rf build log

# DDS discovery stays inside the container unless overridden with -e.
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source /opt/heli/ros2_ws/install/setup.bash && exec \"$@\"", "heli"]
CMD ["ros2", "run", "heli_bringup", "heli_run"]
