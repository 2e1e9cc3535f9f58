# YADE reference: quasi-static primary drainage and imbibition with UnsaturatedEngine
# (TwoPhaseFlowEngine's quasi-static invasion) on our frozen packing packing_N1000.txt.
# Run from this folder:  yade -j1 -n -x make_reference.py     -> results.json, cells.csv, throats.csv
# Written for the multigrain project (our own driver, not YADE code).
#
# Scene: six zero-thickness walls (aabbWalls at the '# box' of the packing; body ids
# 0..5 = xmin, xmax, ymin, ymax, zmin, zmax) and the spheres (ids 6.., sphere line k -> id k+6),
# nothing moves (no engine runs; the UnsaturatedEngine is driven from Python as in YADE's
# example drainage-2PFV-Yuan_and_Chareyre_2017.py).
# UnsaturatedEngine hard-wires its reservoirs: boundingCells[2] (the ymin wall) is the
# wetting reservoir at pressure bndCondValue[2], boundingCells[3] (the ymax wall) the
# non-wetting reservoir at bndCondValue[3]; capillary pressure pc = bndCondValue[3] - bndCondValue[2].
# So the non-wetting phase enters at ymax (our "y_hi"), the wetting phase leaves at ymin ("y_lo").
import os, sys, json, math

HERE = os.getcwd()
PACKING = os.environ.get("UD_PACKING", "packing_N1000.txt")
GAMMA = 0.0728          # surface tension [N/m]
NLEVELS = 40
OUTTAG = os.environ.get("UD_TAG", "")


def load():
    box = None
    rows = []
    for line in open(os.path.join(HERE, PACKING)):
        if line.startswith("# box"):
            box = [float(v) for v in line.split("=")[1].split()]
        elif not line.startswith("#") and line.strip():
            rows.append([float(v) for v in line.split()])
    return box, rows


BOX, SPHERES = load()


def scene():
    O.reset()
    O.materials.append(FrictMat(young=1e8, poisson=0.3, frictionAngle=0, density=2600, label="m"))
    O.bodies.append(aabbWalls([Vector3(*BOX[:3]), Vector3(*BOX[3:])], thickness=0, material="m"))
    for x, y, z, r in SPHERES:
        O.bodies.append(sphere((x, y, z), r, material="m", fixed=True))
    O.dt = 1e-6


def engine(trapped=True, invade_boundary=True):
    e = UnsaturatedEngine()
    e.surfaceTension = GAMMA
    e.isPhaseTrapped = trapped
    e.isInvadeBoundary = invade_boundary
    e.bndCondIsPressure = [0, 0, 1, 1, 0, 0]
    e.bndCondValue = [0, 0, 0, 0, 0, 0]
    e.boundaryUseMaxMin = [False] * 6          # the flow box is the wall box
    e.initialization()
    return e


def set_pc(e, pc):
    e.bndCondValue = [0, 0, -pc, 0, 0, 0]       # wetting pressure -pc, non-wetting 0


def defaults():
    e = UnsaturatedEngine()
    names = ["surfaceTension", "isPhaseTrapped", "isInvadeBoundary", "entryPressureMethod", "entryMethodCorrection",
             "drainageFirst", "isDrainageActivated", "isImbibitionActivated", "recursiveInvasion", "useFastInvasion",
             "isCellLabelActivated", "initialWetting", "maximumRatioPoreThroatoverPoreBody", "boundaryUseMaxMin",
             "wallIds", "keepTriangulation", "bndCondIsWaterReservoir"]
    out = {}
    for n in names:
        v = getattr(e, n)
        out[n] = list(v) if hasattr(v, "__len__") and not isinstance(v, str) else v
    return out


def geometry(e):
    n = e.nCells()
    cells = []
    for c in range(n):
        cells.append(dict(id=c, v=list(e.getVertices(c)), fictious=int(e.getCellIsFictious(c)),
                          imposed=int(e.getCellPImposed(c)), nwres=int(e.getCellIsNWRes(c)),
                          void=e.getCellVoidVolume(c), rbody=e.getCellInSphereRadius(c)))
    throats = []
    for c in range(n):
        if c >= len(cells):
            break
        vc = set(cells[c]["v"])
        for d in e.getNeighbors(c):
            if d <= c or d >= n:
                continue
            shared = sorted(vc & set(cells[d]["v"]))
            if len(shared) != 3:
                continue
            r = e.getPoreThroatRadius(c, d)
            nw = sum(1 for v in shared if v < 6)
            rm = -1.0
            ri = -1.0
            if nw == 0:
                b = [O.bodies[v] for v in shared]
                args = []
                for bb in b:
                    args += [bb.state.pos, bb.shape.radius]
                rm = e.getMSPRcByPosRadius(*args)
                ri = e.getEffRcByPosRadius(*args)
            throats.append(dict(c1=c, c2=d, v=shared, nwall=nw, r=r, r_msp=rm, r_inscribed=ri))
    return cells, throats


def saturation(e):
    return e.getSaturation(False)


def events(trapped, invade_boundary, near_w):
    """Exact drainage: raise pc to just above the next entry value (getMinDrainagePc) each time."""
    e = engine(trapped, invade_boundary)
    out = []
    breakthrough = None
    for it in range(100000):
        p = e.getMinDrainagePc()
        if p <= 0:
            break
        pc = p * (1 + 1e-9)
        set_pc(e, pc)
        e.invasion()
        s = saturation(e)
        out.append([p, s])
        if breakthrough is None and any(e.getCellSaturation(c) == 0.0 for c in near_w):
            breakthrough = p
    return out, breakthrough, e


def levels_run(trapped, invade_boundary, levels, ncells):
    e = engine(trapped, invade_boundary)
    e.isDrainageActivated = True
    e.isImbibitionActivated = False
    drain = []
    first_nw_level = [-1] * ncells
    for k, pc in enumerate(levels):
        set_pc(e, pc)
        e.invasion()
        drain.append([pc, saturation(e), e.getSaturation(True) if invade_boundary else None])
        for c in range(ncells):
            if first_nw_level[c] < 0 and e.getCellSaturation(c) == 0.0:
                first_nw_level[c] = k
    e.isDrainageActivated = False
    e.isImbibitionActivated = True
    imb = []
    for pc in reversed(levels):
        set_pc(e, pc)
        e.invasion()
        imb.append([pc, saturation(e), e.getSaturation(True) if invade_boundary else None])
    return drain, imb, first_nw_level


def main():
    scene()
    e0 = engine()
    cells, throats = geometry(e0)
    ncells = len(cells)
    # cells next to the wetting reservoir (finite neighbours of imposed, non-NW cells)
    wres = set(c["id"] for c in cells if c["imposed"] and not c["nwres"])
    near_w = sorted(set(d for c in wres for d in e0.getNeighbors(c) if d < ncells and not cells[d]["imposed"]))
    first_entry = e0.getMinDrainagePc()
    interior = [t for t in throats if t["nwall"] == 0]
    msp_diff = max(abs(t["r"] - t["r_msp"]) for t in interior)
    res = dict(yade_version=version, packing=PACKING, box=BOX, n_spheres=len(SPHERES), surface_tension=GAMMA,
               n_cells=ncells, n_throats=len(throats),
               max_abs_throat_radius_minus_getMSPRcByPosRadius_interior=msp_diff, unsaturatedengine_defaults=defaults(), first_entry_pc=first_entry, runs={})
    for tag, trapped, ib in [("trapping", True, True), ("no_trapping", False, True), ("trapping_no_invade_boundary", True, False)]:
        ev, bt, e = events(trapped, ib, near_w)
        pcs = [p for p, s in ev]
        s_end = ev[-1][1] if ev else 1.0
        # levels: from 0.9 x first entry to the pc where the drainage curve ends, NLEVELS linear steps
        pmax = pcs[-1] * 1.02 if pcs else first_entry * 2
        pmin = 0.9 * pcs[0] if pcs else first_entry
        lv = [pmin + (pmax - pmin) * k / (NLEVELS - 1) for k in range(NLEVELS)]
        drain, imb, first_level = levels_run(trapped, ib, lv, ncells)
        run = dict(trapped=trapped, isInvadeBoundary=ib, breakthrough_pc=bt, n_events=len(ev),
                   first_event_pc=pcs[0] if pcs else None, last_event_pc=pcs[-1] if pcs else None,
                   final_saturation=s_end, events_pc_saturation=ev, levels=lv,
                   drainage_pc_saturation=[[a, b] for a, b, c in drain],
                   drainage_saturation_with_side_cells=[c for a, b, c in drain],
                   imbibition_pc_saturation=[[a, b] for a, b, c in imb],
                   imbibition_saturation_with_side_cells=[c for a, b, c in imb])
        res["runs"][tag] = run
        if tag == "trapping":
            for c in cells:
                c["first_nw_level"] = first_level[c["id"]]
        print("UD", tag, "events", len(ev), "first", run["first_event_pc"], "breakthrough", bt, "last", run["last_event_pc"], "S_end", s_end)
        sys.stdout.flush()
    with open(os.path.join(HERE, OUTTAG + "results.json"), "w") as f:
        json.dump(res, f, indent=1)
    with open(os.path.join(HERE, OUTTAG + "cells.csv"), "w") as f:
        f.write("cell,v0,v1,v2,v3,fictious,imposed,nw_reservoir,void_volume,inscribed_radius,first_nw_level\n")
        for c in cells:
            f.write("%d,%d,%d,%d,%d,%d,%d,%d,%.10g,%.10g,%d\n" % (c["id"], *c["v"], c["fictious"], c["imposed"], c["nwres"],
                                                                  c["void"], c["rbody"], c["first_nw_level"]))
    with open(os.path.join(HERE, OUTTAG + "throats.csv"), "w") as f:
        f.write("cell1,cell2,v0,v1,v2,n_wall_vertices,throat_radius,inscribed_radius\n")
        for t in throats:
            f.write("%d,%d,%d,%d,%d,%d,%.9g,%.9g\n" % (t["c1"], t["c2"], *t["v"], t["nwall"], t["r"], t["r_inscribed"]))
    print("UD done", ncells, "cells", len(throats), "throats")


main()
