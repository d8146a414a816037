# syntax=docker/dockerfile:1
# marsdeploy on a full ROS 2 Jazzy install: colcon-built marsdeploy_ros, ros2 run / ros2 launch.
#   docker build -t marsdeploy .
#   docker run --rm -v "$PWD/runs:/runs" marsdeploy                      # the launch file
#   docker run --rm marsdeploy ros2 run marsdeploy_ros simulator --ros-args -p real_time_factor:=0.0
FROM ros:jazzy-ros-base

# PEP 668: Python packages go into a venv that still sees the system's ROS packages
RUN apt-get update && apt-get install -y --no-install-recommends python3-venv python3-pip \
    && rm -rf /var/lib/apt/lists/*
ENV VIRTUAL_ENV=/opt/marsdeploy-venv
RUN python3 -m venv --system-site-packages $VIRTUAL_ENV
ENV PATH=$VIRTUAL_ENV/bin:$PATH

WORKDIR /ws
COPY pyproject.toml README.md ./
COPY sim_core ./sim_core
COPY tools ./tools
RUN pip install --no-cache-dir . mcap mcap-ros2-support
COPY ros2_ws/src ./src
RUN . /opt/ros/jazzy/setup.sh && colcon build --base-paths src \
    && pip install --no-cache-dir --no-deps ./src/marsdeploy_ros ./src/marsdeploy_fsw

COPY <<'ENTRY' /entrypoint.sh
#!/bin/bash
set -e
source /opt/ros/jazzy/setup.bash
source /ws/install/setup.bash
exec "$@"
ENTRY
RUN chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "launch", "marsdeploy_ros", "deployment_launch.py", "record:=/runs/deployment.mcap"]
