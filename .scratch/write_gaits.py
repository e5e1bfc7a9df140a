import json
ch = json.load(open('.scratch/chosen.json'))
MOT = {'biped4': 'r_hip_yaw, r_ankle_roll, l_hip_yaw, l_ankle_roll',
       'biped6': 'r_hip_yaw, r_hip_roll, r_ankle_roll, l_hip_yaw, l_hip_roll, l_ankle_roll'}
def fmt(rows):
    return "\n".join("        (" + ", ".join(f"{v:+d}" if v else " 0" for v in r) + ")," for r in rows)
body = []
for robot, g in ch.items():
    body.append(f"# {robot} motors: {MOT[robot]}.")
    for beh, rows in g.items():
        body.append(f"_{robot.upper()}_{beh.upper()} = (\n{fmt(rows)}\n)")
    body.append("")
open('.scratch/gait_tables.py','w').write("\n".join(body))
