import numpy as np, fit_eval as fe, dynmodel as dm
seqs=fe.load()
for n,s in seqs.items():
    if not n.startswith('replay'): continue
    R=s['runs']  # (8,T+1,12)
    per=np.abs(R[:,1:,11]).sum(1)*dm.DT; mean=np.abs(R[:,1:,11].mean(0)).sum()*dm.DT
    sp=np.hypot(R[:,1:,9],R[:,1:,10]).sum(1)*dm.DT; spm=np.hypot(R[:,1:,9].mean(0),R[:,1:,10].mean(0)).sum()*dm.DT
    # jitter std of yaw rate across headings
    js=R[:,1:,11].std(0).mean()
    print(n,'turn per-heading median %.2f, turn of heading-mean yaw-rate %.2f (%.0f%%) | path %.2f vs %.2f | yaw-rate std across headings %.3f'%(np.median(per),mean,100*(mean/np.median(per)-1),np.median(sp),spm,js))
