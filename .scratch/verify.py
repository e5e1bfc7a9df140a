import json, sys, numpy as np
from bipedrl import reference, actions, robots

MIR = {'biped4': ([2,3,0,1], [-1,-1,-1,-1]), 'biped6': ([3,4,5,0,1,2], [-1]*6)}
def mirror(robot, rows):
    perm, sg = MIR[robot]; rows = np.asarray(rows); return rows[:, perm] * np.array(sg)
def check(robot, beh, rows, qnoise=None):
    a = np.array([actions.encode(r) for r in rows]); a = np.resize(a, 500)
    spec = robots.load(robot); q = spec.stand_qpos.copy()
    if qnoise is not None: q[spec.qpos_adr] += np.random.default_rng(qnoise).uniform(-.02,.02,spec.motors)
    tr = reference.rollout(robot, a, q)
    p = tr.torso_pos[:, :2]
    return dict(fell=bool(tr.fallen.any()), dx=round(p[-1,0],3), dy=round(p[-1,1],3), yaw=round(np.degrees(tr.yaw[-1]),1), maxyaw=round(np.degrees(np.abs(tr.yaw).max()),1), maxd=round(np.linalg.norm(p,axis=1).max(),3))
if __name__ == "__main__":
    res = json.load(open(sys.argv[1]))
    for d, beh, seed, (sc, rows) in res:
        robot = {'A':'biped4','D':'biped6'}[d]
        print(d, beh, seed, check(robot, beh, rows), check(robot, beh, rows, 1))
        if beh in ('left', 'turn_left'):
            print('  mirror', check(robot, beh, mirror(robot, rows)))
