# The paper's simulation rod (s4), on the paper's UAV (2.3562 kg).
# Every key is a field of tdacm.model.params.SimParams; units SI, angles rad.
# Frames: world z up; uav FLU at the CoM; the arm runs along arm_base x; tip frame at X = L.
arm:
  length: 0.4            # m. Not given in the paper; 0.4 m makes EI = 0.0393 N m^2 buckle as a
                         # cantilever at pi^2 EI / (4 L^2) = 0.61 N (FACTS) and matches the hardware.
  radius: 0.001          # m, backbone radius (paper)
  density: 6450.0        # kg/m^3 (paper)
  young: 5.0e+10         # Pa (paper)
  poisson: 0.33          # G = E / (2 (1 + nu)) (paper)
  damping: 1.0e+9        # Pa s, Kelvin-Voigt viscosity (paper's "material damping coefficient")
  tendon_radius: 0.02    # m, tendon-to-centreline distance (paper)
  tendon_angles: [0.0, 1.5707963267948966, 3.141592653589793, 4.71238898038469]
                         # tendon i at r (0, cos a_i, sin a_i): T1 +y, T2 +z, T3 -y, T4 -z
  tendon_stiffness: 2000.0  # N/m spool-to-tip tendon stiffness (displacement mode only)
  tip_mass: 0.0          # kg; the paper's simulation carries no tip payload
  tip_inertia: [0.0, 0.0, 0.0]  # kg m^2 about the tip frame axes
  basis:
    strains: [torsion, bend_y, bend_z, extension]  # active strains (shear off)
    sections:            # one constant-strain section: the paper's model
      - {length_fraction: 1.0, degree: 0}
    gauss_points: 3      # Gauss-Legendre points per section
uav:
  mass: 2.3562           # kg (paper)
  inertia: [0.0217, 0.0217, 0.04]  # kg m^2, diagonal about the CoM (typical 2.4 kg quad; assumed)
  inner_loop:
    vel_bandwidth: 3.0   # rad/s, velocity P gain (1/s)
    vel_integral: 1.0    # 1/s^2, velocity I gain
    att_bandwidth: 15.0  # rad/s, roll/pitch loop natural frequency
    att_damping: 0.9
    yaw_bandwidth: 8.0   # rad/s
    max_tilt: 0.6108652381980153  # rad (35 deg)
    thrust_min: 2.0      # N
    thrust_max: 50.0     # N (about 2.1 x the hover thrust)
    torque_max: [2.0, 2.0, 0.5]   # N m
    motor_time_constant: 0.02     # s, first-order thrust/torque lag
    max_speed: 2.0       # m/s set-point clamp
    max_yaw_rate: 1.5    # rad/s set-point clamp
    mass_estimate: null  # kg fed forward by the loop; null = UAV + arm
wall:
  enabled: true
  point: [0.0, 0.0, 0.0] # the target wall is the world XZ plane (paper s4)
  normal: [0.0, -1.0, 0.0]  # unit normal to the free side (the robot approaches from y < 0)
  k_e: 10000.0           # N/m penalty stiffness (paper's k_e)
  c_e: 0.0               # N s/m normal damping
  mu: 0.0                # Coulomb friction coefficient
  v_slip: 0.001          # m/s friction regularisation speed
  contact_offset: [0.0, 0.0, 0.0]  # m, contact point in the tip frame
  backbone_contact: true  # backbone nodes are kept out of the wall too (F/T sees the tip only)
sensors:
  ft_force_noise: 0.005  # N std (Nano17-class)
  ft_torque_noise: 2.5e-05  # N m std
  ft_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # [m; f] in ft
  mocap_pos_noise: 0.0002  # m std
  mocap_rot_noise: 0.001   # rad std
T_uav_base:              # arm base in uav: ahead of and below the CoM, arm along uav x
  xyz: [0.15, 0.0, -0.05]
  quat_xyzw: [0.0, 0.0, 0.0, 1.0]
T_tip_cam:               # optical frame (z forward = tip x, x right = -tip y, y down = -tip z)
  xyz: [-0.02, 0.0, 0.03]
  quat_xyzw: [-0.5, 0.5, -0.5, 0.5]
T_tip_ft:                # ATI convention: z along the tool axis (tip x)
  xyz: [0.0, 0.0, 0.0]
  quat_xyzw: [0.5, 0.5, 0.5, 0.5]
gravity: [0.0, 0.0, -9.81]  # m/s^2 world
dt: 0.001                # s, physics step
theta: 0.55              # implicitness of the linearly-implicit step (0.5 = midpoint)
