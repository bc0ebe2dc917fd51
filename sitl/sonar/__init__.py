"""An emulated Blue Robotics Ping360 scanning sonar: echo physics (:mod:`sitl.sonar.physics`), the
device's side of the Ping protocol (:mod:`sitl.sonar.ping360`) and its UDP port (:mod:`sitl.sonar.udp`)."""
