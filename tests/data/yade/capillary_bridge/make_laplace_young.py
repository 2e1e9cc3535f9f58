# YADE reference: Laplace-Young liquid bridges between two equal spheres, from YADE's own
# example solver examples/capillaryLaplaceYoung/solveLaplace_uc.py (+ solveLiqBridge.py),
# loaded from the installed YADE documentation folder (not copied).
# Run from this folder:  yade -j1 -n -x make_laplace_young.py     -> laplace_young.csv
# Written for the multigrain project (our own driver, not YADE code).
#
# For each contact angle theta and dimensionless suction u* = uc R / gamma, solveLaplace_uc
# integrates the bridge profile for a list of filling angles delta1 (Lian et al. 1993 finite
# differences, step deltaZ, halved until the profile reaches its neck) and keeps the stable
# physical bridges (distance >= 0, volume >= the volume at the largest distance).
# YADE's scaling (rRatio = R2/R1 >= 1, everything by the LARGER radius R2):
#   dist* = s / R2, V* = V / R2^3, F* = F / (2 pi gamma R2), u* = uc R2 / gamma.
# This driver also writes them in the variables of our contract (by the SMALLER radius R1,
# F by gamma R1): s*/R1 = dist* r, V/R1^3 = V* r^3, F/(gamma R1) = 2 pi F* r, Pc R1/gamma = u*/r.
import os, sys, math, time
import numpy
from math import sin, cos, tan, pi, sqrt, radians

EX = "/usr/share/doc/yade/examples/capillaryLaplaceYoung"
HERE = os.getcwd()
THETAS = [float(a) for a in os.environ.get("LY_THETAS", "0 30").split()]
USTARS = [float(a) for a in os.environ.get("LY_USTARS", "1 2 5 10 20 50 100 200 500 1000").split()]
RRATIOS = [float(a) for a in os.environ.get("LY_RRATIOS", "1 2").split()]
DELTAZ = float(os.environ.get("LY_DELTAZ", "2e-6"))
OUT = os.environ.get("LY_OUT", "laplace_young.csv")
# filling angles on the smaller sphere [deg]: every 0.5 deg up to 40 (2 deg above) for
# u* <= 100, every 0.05 deg up to 15 deg for the small bridges of u* > 100
DELTA1 = numpy.unique(numpy.concatenate([numpy.arange(0.5, 40.0, 0.5), numpy.arange(40.0, 89.5, 2.0)]))
DELTA1_SMALL = numpy.round(numpy.arange(0.05, 15.0001, 0.05), 10)

g = dict(globals())
cwd = os.getcwd()
os.chdir(EX)
exec(open(os.path.join(EX, "solveLaplace_uc.py")).read(), g)
os.chdir(cwd)
solveLaplace_uc = g["solveLaplace_uc"]

rows = []
t0 = time.time()
for r in RRATIOS:
    for th in THETAS:
        for u in USTARS:
            sol = solveLaplace_uc(th, r, u, (DELTA1 if u <= 100 else DELTA1_SMALL).copy(), DELTAZ, 0)
            dmax = sol[:, 0].max()
            for k in range(sol.shape[0]):
                dist, uc, V, F, d1, d2 = sol[k, :6]
                rows.append([r, th, u, d1, d2, dist, V, F, int(dist == dmax),
                             dist * r, V * r**3, 2 * pi * F * r, u / r])
            print("LY r=%g theta=%g u*=%g: %d stable bridges, rupture dist*=%.6g (%.0f s)" % (r, th, u, sol.shape[0], dmax, time.time() - t0))
            sys.stdout.flush()

with open(os.path.join(HERE, OUT), "w") as f:
    f.write("# YADE %s examples/capillaryLaplaceYoung/solveLaplace_uc.py, deltaZ=%g (halved where needed); stable bridges only\n" % (version, DELTAZ))
    f.write("# yade_*: YADE's variables (by R2, F by 2 pi gamma R2); s_star,V_star,F_star,dp_star: by R1 (F by gamma R1), Pc R1/gamma\n")
    f.write("rRatio,theta_deg,yade_uStar,delta1_deg,delta2_deg,yade_dist,yade_V,yade_F,is_rupture,s_star,V_star,F_star,dp_star\n")
    for row in rows:
        f.write("%g,%g,%g,%.10g,%.10g,%.12g,%.12g,%.12g,%d,%.12g,%.12g,%.12g,%.12g\n" % tuple(row))
print("LY rows", len(rows))
