# Driver: YADE TwoPhaseFlowEngine MSP entry radius of 40 random three-sphere throat sections.
# Run from this folder: yade -j1 -n -x make_reference.py  (writes results.json)
import numpy as np, json
rng = np.random.default_rng(17)
rows = []
e = TwoPhaseFlowEngine()
for k in range(40):
    r = rng.uniform(0.5e-3, 1.5e-3, 3)
    # triangle with gaps from slight overlap to wide open
    gap = rng.uniform(-0.05, 0.6, 3) * r.mean()
    # place A at origin, B along x, C by two distances
    dab = r[0] + r[1] + gap[0]; dac = r[0] + r[2] + gap[1]; dbc = r[1] + r[2] + gap[2]
    x = (dab**2 + dac**2 - dbc**2) / (2 * dab)
    y2 = dac**2 - x**2
    if y2 <= 0: continue
    A = Vector3(0, 0, 0); B = Vector3(dab, 0, 0); C = Vector3(x, np.sqrt(y2), 0)
    rc = e.getMSPRcByPosRadius(A, r[0], B, r[1], C, r[2])
    reff = e.getEffRcByPosRadius(A, r[0], B, r[1], C, r[2])
    rows.append(dict(a=[0, 0, 0], b=[dab, 0, 0], c=[x, float(np.sqrt(y2)), 0], radii=r.tolist(),
                     msp_radius=rc, inscribed_radius=reff))
json.dump(rows, open("results.json", "w"), indent=1)
print(len(rows))
