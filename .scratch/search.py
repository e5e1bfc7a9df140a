import sys, os, numpy as np, mujoco, multiprocessing as mp, json, time
sys.path.insert(0, os.path.dirname(__file__))
import gen
DES = {
 'A': [('hip_yaw','0 0 1',0.6,'hip'),('ankle_roll','1 0 0',0.5,'ankle')],
 'B': [('hip_roll','1 0 0',0.5,'hip'),('hip_pitch','0 1 0',0.6,'hip')],
 'C': [('hip_yaw','0.5 0 0.866',0.6,'hip'),('ankle_roll','1 0 0',0.5,'ankle')],
 'D': [('hip_yaw','0 0 1',0.6,'hip'),('hip_roll','1 0 0',0.4,'hip'),('ankle_roll','1 0 0',0.5,'ankle')],
 'F': [('hip_yaw','0 0 1',0.6,'hip'),('hip_roll','1 0 0',0.4,'hip'),('hip_pitch','0 1 0',0.6,'hip')],
}
T = 250; STEP = 0.1; P = 16
_M = {}
def model(d):
    if d not in _M:
        _M[d] = mujoco.MjModel.from_xml_string(gen.build('x','x',DES[d],'0.02',30,4,0.5,0.01))
    return _M[d]
def roll(d, rows, noise=None):
    m = model(d); da = mujoco.MjData(m); mujoco.mj_resetDataKeyframe(m, da, 0)
    if noise is not None:
        da.qpos[7:] += np.random.default_rng(noise).uniform(-0.02, 0.02, m.nq - 7)
    lo, hi = m.jnt_range[m.actuator_trnid[:,0]].T
    tgt = np.zeros(m.nu); out = []
    for t in range(T):
        tgt = np.clip(tgt + rows[t % len(rows)] * STEP, lo, hi); da.ctrl[:] = tgt
        for _ in range(5): mujoco.mj_step(m, da)
        r = da.xmat[1].reshape(3,3)
        out.append((*da.xpos[1], np.arctan2(r[1,0], r[0,0]), np.arccos(np.clip(r[2,2],-1,1))))
    return np.array(out)
def score(d, beh, rows):
    return min(score1(d, beh, rows, n) for n in NOISES)
NOISES = [None, 7] if os.environ.get("ROBUST", "1") == "1" else [None]
def score1(d, beh, rows, noise):
    o = roll(d, rows, noise); yaw = np.unwrap(o[:,3]); x, y, z, tilt = o[:,0], o[:,1], o[:,2], o[:,4]
    fall = (z < 0.18) | (tilt > np.deg2rad(50))
    if fall.any():
        return -1 + np.argmax(fall) / T
    hpen = max(0, np.abs(yaw).max() - np.deg2rad(15)) * 6
    dist = np.hypot(x, y).max()
    s = {'forward': x[-1] - hpen - 0.3*abs(y[-1]), 'backward': -x[-1] - hpen - 0.3*abs(y[-1]),
         'left': y[-1] - hpen - 0.3*abs(x[-1]), 'right': -y[-1] - hpen - 0.3*abs(x[-1]),
         'turn_left': 0.3*yaw[-1] - 6*max(0, dist - 0.07), 'turn_right': -0.3*yaw[-1] - 6*max(0, dist - 0.07)}[beh]
    return s - 0.05 * tilt.max()
def job(args):
    d, beh, seed = args
    rng = np.random.default_rng(seed); m = model(d).nu
    p = np.full((P, m, 3), 1/3); best = (-9, None); N = 32; E = 6
    for it in range(int(os.environ.get("IT",20))):
        samp = np.array([[[rng.choice(3, p=p[i,j]) for j in range(m)] for i in range(P)] for _ in range(N)]) - 1
        sc = np.array([score(d, beh, s) for s in samp])
        idx = np.argsort(sc)[-E:]
        if sc[idx[-1]] > best[0]: best = (float(sc[idx[-1]]), samp[idx[-1]].tolist())
        freq = np.stack([(samp[idx] == k-1).mean(0) for k in range(3)], -1)
        p = 0.7 * p + 0.3 * freq; p = np.clip(p, 0.02, 1); p /= p.sum(-1, keepdims=True)
    return d, beh, seed, best
if __name__ == '__main__':
    jobs = [tuple(j.split(':')[:2]) + (int(j.split(':')[2]),) for j in sys.argv[1].split(',')]
    t = time.time()
    with mp.Pool(int(sys.argv[3])) as pool:
        res = pool.map(job, jobs, chunksize=1)
    out = os.environ.get('OUT', '.')
    json.dump(res, open(f'{out}/res_{os.environ["TAG"]}.json', 'w'))
    for d, b, s, (sc, rows) in res: print(d, b, s, round(sc, 3))
    print('time', time.time() - t)
