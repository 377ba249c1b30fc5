# Joint dynamics for the Franka Emika Panda as shipped in pybullet_data (franka_panda/panda.urdf).
#
# Source: MuJoCo Menagerie, franka_emika_panda/panda.xml (google-deepmind/mujoco_menagerie),
# whose default class "panda" gives every arm joint armature="0.1" and damping="1". Menagerie
# sets no frictionloss, so frictionloss is 0 here. Gaz et al., "Dynamic Identification of the
# Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
# Optimization", RA-L 2019, identify a sigmoid friction model per joint; its parameters are not
# transcribed here because they were not checked against the paper. Add them as frictionloss
# once verified.
#
# Units: damping [N·m·s/rad] (fingers [N·s/m]), frictionloss [N·m], armature [kg·m²].
# Armature has no URDF element: it is written to the MJCF only (PyBullet has no equivalent).
robot: panda
source: "MuJoCo Menagerie franka_emika_panda/panda.xml, default class 'panda' (armature 0.1, damping 1)"
joints:
  panda_joint1: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
  panda_joint2: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
  panda_joint3: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
  panda_joint4: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
  panda_joint5: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
  panda_joint6: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
  panda_joint7: {damping: 1.0, frictionloss: 0.0, armature: 0.1}
