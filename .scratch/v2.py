import json, numpy as np, sys
sys.path.insert(0,'.scratch')
from verify import check, mirror
res = {(d,b): rows for d,b,s,(sc,rows) in json.load(open('.scratch/res_AD.json'))}
def a2d(rows): rows=np.asarray(rows); z=np.zeros((len(rows),1),int); return np.hstack([rows[:,:1],z,rows[:,1:3],z,rows[:,3:]])
for b in ['forward','backward','right','turn_left']:
    r = a2d(res[('A',b)])
    print(b, check('biped6', b, r), check('biped6', b, r, 2))
    print(' mir', check('biped6', b, mirror('biped6', r)))
print('A right mirrored', check('biped4','left',mirror('biped4',res[('A','right')]),3))
