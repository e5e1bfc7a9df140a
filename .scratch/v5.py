import json, numpy as np, sys
sys.path.insert(0,'.scratch')
from verify import check, mirror
ch=json.load(open('.scratch/chosen.json'))
L=np.array(ch['biped6']['left']); R=mirror('biped6',L)
for k in [1,2,4,8]:
    rows=np.vstack([L]*k+[R]*k)
    print(k, [check('biped6','forward',rows,n) for n in [None,1,2,3]])
