# SpikingSoft: one Double Threshold Spiking neuron per segment (Table I).
name: dts
c_q: 5.0      # input gain C_q
c_t: 0.1      # torque per spike C_t, N·m
tau: 0.1      # membrane time constant, s
bound: 3.25   # the action (mu_s, sigma_s) lies in [-bound, bound]
