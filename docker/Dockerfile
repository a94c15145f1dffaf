# A ROS 2 Jazzy container for the robot's Jetson TX2 (JetPack 4.x = Ubuntu 18.04 on the host;
# Jazzy needs Ubuntu 24.04, which this image provides). NOT BUILT OR TESTED in this repository's
# CI: the development machine has no Docker engine. Treat it as a starting point.
#
#   docker build -f docker/Dockerfile -t crawler_sm_adrc .          # on the TX2 (arm64) or with buildx
#   docker run --rm -it --network host --ipc host \
#       -v /dev/shm:/dev/shm crawler_sm_adrc \
#       ros2 launch crawler_sm_adrc robot.launch.py
#
# --network host: SocketCAN's can0 is a network interface, and DDS must see the host's
# localisation stack; bring can0 up on the host (docs/can.md: ip link ... restart-ms 100).
FROM ros:jazzy-ros-base

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-numpy python3-yaml python3-can python3-pip \
    && rm -rf /var/lib/apt/lists/* \
    && pip3 install --break-system-packages cantools

WORKDIR /ws
COPY . src/crawler_sm_adrc
RUN . /opt/ros/jazzy/setup.sh && colcon build --packages-select crawler_sm_adrc

# Every ROS process in the container sources the workspace.
RUN printf '. /opt/ros/jazzy/setup.sh\n. /ws/install/setup.sh\nexec "$@"\n' > /entrypoint.sh \
    && chmod +x /entrypoint.sh
ENTRYPOINT ["/bin/bash", "/entrypoint.sh"]
CMD ["ros2", "launch", "crawler_sm_adrc", "robot.launch.py"]
