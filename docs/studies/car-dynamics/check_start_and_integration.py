import json, numpy as np, math
D=np.load('data_car.npz')
tr=json.load(open('../../../sim/tests/data/mujoco_sensor_traces.json'))['robots']['car']['traces']
for j in [0,10]:
    name=[k for k in D.files if k.startswith('own/') and k.endswith(f'-{j}')][0]
    o=D[name]; ch=tr[j]['channels']
    x=np.array(ch['x'])-ch['x'][0]; y=np.array(ch['y'])-ch['y'][0]
    for t in [1,2,5,10,20,50,100]:
        print(j,t,'trace vf %.4f own %.4f | w %.3f %.3f | xy %.3f %.3f own %.3f %.3f'%(ch['speed_forward'][t],o[t,3],ch['yaw_rate'][t],o[t,5],x[t],y[t],o[t,0]-o[0,0],o[t,1]-o[0,1]))
    print('contacts', ch['contacts'][:5])
# midpoint integration check
dt=0.04
errs=[]
for k in D.files:
    if not k.startswith('run/hold'): continue
    r=D[k][0].astype(float)
    h=r[0,2]; x=r[0,0]; y=r[0,1]
    for t in range(len(r)-1):
        w=(r[t,5]+r[t+1,5])/2; hm=h+w*dt/2
        vf=(r[t,3]+r[t+1,3])/2; vl=(r[t,4]+r[t+1,4])/2
        x+= (vf*math.cos(hm)-vl*math.sin(hm))*dt; y+=(vf*math.sin(hm)+vl*math.cos(hm))*dt; h+=w*dt
    dh=math.atan2(math.sin(h-r[-1,2]),math.cos(h-r[-1,2]))
    path=np.sum(np.hypot(np.diff(r[:,0]),np.diff(r[:,1])))
    errs.append((k, math.hypot(x-r[-1,0],y-r[-1,1]), path, dh))
for e in errs[:8]: print(e)
