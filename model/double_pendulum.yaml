# A planar double pendulum in the y-z plane: test model with a textbook closed form.
# Both angles rotate about +x; zero is hanging straight down; q1 absolute, q2 relative.
name: double_pendulum
gravity: [0.0, 0.0, -9.81]
segments:
  - {name: upper, mass: 1.7, com: [0.0, 0.0, -0.31], inertia: {xx: 0.061, yy: 0.061, zz: 0.002}, length: 0.8}
  - {name: lower, mass: 0.9, com: [0.0, 0.0, -0.23], inertia: {xx: 0.027, yy: 0.027, zz: 0.001}, length: 0.6}
joints:
  - name: shoulder
    parent: ground
    child: upper
    axes: [{coordinate: q1, type: revolute, axis: [1, 0, 0], positive: "upper link swings forward (+y)"}]
  - name: elbow
    parent: upper
    child: lower
    origin: [0.0, 0.0, -0.8]
    axes: [{coordinate: q2, type: revolute, axis: [1, 0, 0], positive: "lower link swings forward relative to the upper"}]
