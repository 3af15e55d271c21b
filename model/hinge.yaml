# A single rigid body on a hinge about x with an off-axis centre of mass: test model.
name: hinge
gravity: [0.0, 0.0, -9.81]
segments:
  - {name: body, mass: 2.5, com: [0.05, 0.1, -0.3], inertia: {xx: 0.04, yy: 0.05, zz: 0.02, xy: 0.003, xz: -0.002, yz: 0.004}}
joints:
  - name: hinge
    parent: ground
    child: body
    origin: [0.0, 0.2, 1.0]
    axes: [{coordinate: angle, type: revolute, axis: [1, 0, 0], positive: "rotation about +x (the COM swings forward)"}]
