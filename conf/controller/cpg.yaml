# Matsuoka CPG (Liu, Onal & Fu, T-RO 2023) with the paper's GA-tuned constants; the action is the tonic inputs.
name: cpg
amplitude: 2.30
self_inhibition: 10.05
mutual_inhibition: 2.18
tau_r: 0.56        # discharge rate (membrane time constant), s
tau_a: 1.76        # adaptation rate, s
w_ahead: 9.13      # coupling from the segment nearer the head
w_behind: 0.73     # coupling from the segment nearer the tail
c_t: 0.1           # N·m per unit of A·(z_e - z_f)
tonic_max: 1.5     # tonic inputs lie in [0, tonic_max]
x0: 0.1            # initial extensor potential (breaks the pair's symmetry)
