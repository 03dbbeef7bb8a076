# The snake's physical constants, shared by every size (SI units); README "Where the paper is vague" gives the reasons.
# Not a size of its own: pick a size (snake=3x3) and override these as snake.length=4.5 etc.
length: 3.0             # body length L, m (the paper does not give it); every size sets its own: 2 m per segment
radius: 0.25
density: 1.0
youngs_modulus: 50.0
poisson_ratio: 0.5      # G = E / (1 + nu), as PyElastica's snake example computes it
damping: 2.0e-3         # AnalyticalLinearDamper damping_constant
dt: 1.0e-3              # physics substep, s
gravity: 9.80665        # |g| along -z
friction: true
froude: 0.1             # mu = L / (period^2 |g| froude)
period: 1.0
kinetic_mu_ratios: [1.0, 1.0e-4, 1.0]   # [forward, backward, sideways] in units of mu
static_mu: [0.0, 0.0, 0.0]
plane_k: 1.0
plane_nu: 1.0e-6
slip_velocity_tol: 1.0e-8
dilatation_bounds: [0.5, 1.5]           # an element outside this stretch destroys the snake
