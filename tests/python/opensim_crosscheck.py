"""OpenSim 4 (pip package `opensim`) on propel's exported model: the independent reference of the
OpenSim cross-check tests (tests/it/opensim_crosscheck.rs). Prints JSON on stdout.

usage:
  opensim_crosscheck.py states MODEL.osim STATES.csv
      STATES.csv: header `q.<coord>,...,qd.<coord>,...,qdd.<coord>,...`, one state per row (rad,
      rad/s, rad/s^2). Per state: every marker's position in ground (m), the mass matrix M(q) and
      the inverse-dynamics generalized forces M qdd + C(q, qd) - g(q) (OpenSim's
      InverseDynamicsSolver, gravity the model's), both in the CSV's coordinate order.
  opensim_crosscheck.py ik MODEL.osim MARKERS.trc WEIGHTS.json OUT.mot
      OpenSim's InverseKinematicsTool over the whole file, one IKMarkerTask per marker with the
      weight of WEIGHTS.json ({marker: weight}); accuracy 1e-8. The coordinates are unclamped
      here: with a clamped coordinate at its limit OpenSim's assembler stops at a higher objective
      than the bounded minimum (fei-nta: pro_sup 2-3 deg away, OpenSim's own evaluation of the
      objective lower at propel's solution in 724 of 725 frames); where no limit is active the
      bounded and the unbounded problems have the same minimum, so the test compares the frames
      whose OpenSim solution is inside every limit. Prints the coordinates (rad) per frame.
  opensim_crosscheck.py id MODEL.osim COORDS.mot LOADS.xml OUT.sto
      OpenSim's InverseDynamicsTool with the external loads, no filter on the coordinates (they
      are the filtered angles propel's torques belong to). Prints the generalized forces per frame.
"""
import csv
import json
import math
import os
import sys

import opensim as osim


def speed_index(model, state):
    """For each coordinate name, its index in the state's U vector (found by setting its speed)."""
    out = {}
    cs = model.getCoordinateSet()
    for i in range(cs.getSize()):
        for j in range(cs.getSize()):
            cs.get(j).setSpeedValue(state, 0.0)
        c = cs.get(i)
        c.setSpeedValue(state, 1.0)
        u = state.getU()
        hits = [k for k in range(u.size()) if u.get(k) == 1.0]
        assert len(hits) == 1, (c.getName(), hits)
        out[c.getName()] = hits[0]
    return out


def states(model_path, states_path):
    model = osim.Model(model_path)
    state = model.initSystem()
    uidx = speed_index(model, state)
    with open(states_path) as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    names = [h[2:] for h in header if h.startswith("q.")]
    col = {h: k for k, h in enumerate(header)}
    cs = model.getCoordinateSet()
    markers = model.getMarkerSet()
    matter = model.getMatterSubsystem()
    solver = osim.InverseDynamicsSolver(model)
    n = len(names)
    out = []
    for row in rows:
        v = [float(x) for x in row]
        for name in names:
            cs.get(name).setValue(state, v[col["q." + name]], False)
            cs.get(name).setSpeedValue(state, v[col["qd." + name]])
        model.realizeVelocity(state)
        pos = {}
        for k in range(markers.getSize()):
            m = markers.get(k)
            p = m.getLocationInGround(state)
            pos[m.getName()] = [p.get(0), p.get(1), p.get(2)]
        mm = osim.Matrix()
        matter.calcM(state, mm)
        mass = [[mm.get(uidx[a], uidx[b]) for b in names] for a in names]
        udot = osim.Vector(state.getNU(), 0.0)
        for name in names:
            udot.set(uidx[name], v[col["qdd." + name]])
        model.realizeDynamics(state)
        tau = solver.solve(state, udot)
        out.append({"markers": pos, "mass": mass, "tau": [tau.get(uidx[name]) for name in names]})
    print(json.dumps({"coordinates": names, "states": out}))


def read_storage(path):
    table = osim.TimeSeriesTable(path)
    labels = list(table.getColumnLabels())
    times = list(table.getIndependentColumn())
    cols = {}
    for j, l in enumerate(labels):
        c = table.getDependentColumnAtIndex(j)
        cols[l] = [None if math.isnan(c[i]) else c[i] for i in range(c.size())]
    return times, cols


def ik(model_path, trc, weights_path, out_path):
    model = osim.Model(model_path)
    cs = model.getCoordinateSet()
    for i in range(cs.getSize()):
        cs.get(i).set_clamped(False)
    model.initSystem()
    with open(weights_path) as f:
        weights = json.load(f)
    tool = osim.InverseKinematicsTool()
    tool.setModel(model)
    tool.setMarkerDataFileName(trc)
    tasks = tool.getIKTaskSet()
    for name, w in weights.items():
        t = osim.IKMarkerTask()
        t.setName(name)
        t.setWeight(float(w))
        t.setApply(w > 0)
        tasks.cloneAndAppend(t)
    table = osim.TimeSeriesTableVec3(trc)
    times = table.getIndependentColumn()
    tool.setStartTime(times[0])
    tool.setEndTime(times[len(times) - 1])
    tool.set_accuracy(1e-8)
    tool.setOutputMotionFileName(out_path)
    tool.set_report_errors(False)
    ok = tool.run()
    assert ok, "InverseKinematicsTool failed"
    t, cols = read_storage(out_path)
    # The .mot is in degrees for rotational coordinates.
    cols = {k: [None if x is None else math.radians(x) for x in v] for k, v in cols.items()}
    print(json.dumps({"time": t, "q": cols}))


def inverse_dynamics(model_path, coords, loads_xml, out_path):
    model = osim.Model(model_path)
    model.initSystem()
    here = os.getcwd()
    os.chdir(os.path.dirname(os.path.abspath(loads_xml)))
    try:
        tool = osim.InverseDynamicsTool()
        tool.setModel(model)
        tool.setCoordinatesFileName(os.path.abspath(os.path.join(here, coords)))
        tool.setExternalLoadsFileName(os.path.abspath(loads_xml))
        tool.setLowpassCutoffFrequency(-1.0)
        storage = osim.Storage(os.path.abspath(os.path.join(here, coords)))
        tool.setStartTime(storage.getFirstTime())
        tool.setEndTime(storage.getLastTime())
        tool.setResultsDir(os.path.dirname(os.path.abspath(os.path.join(here, out_path))))
        tool.setOutputGenForceFileName(os.path.basename(out_path))
        ok = tool.run()
        assert ok, "InverseDynamicsTool failed"
    finally:
        os.chdir(here)
    t, cols = read_storage(out_path)
    print(json.dumps({"time": t, "tau": cols}))


def main():
    osim.Logger.setLevelString("error")
    cmd, args = sys.argv[1], sys.argv[2:]
    if cmd == "states":
        states(*args)
    elif cmd == "ik":
        ik(*args)
    elif cmd == "id":
        inverse_dynamics(*args)
    else:
        raise SystemExit(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
