"""Summarises scripts/predict-ab.sh: per protocol and prediction figure, the medians of
both builds, the median pair ratio NEW/OLD, and the estimate at the 12-15 host speed:
the old build's 12-15 update time (1.01 µs on 500×20, 1.25 on the stream) × its
predict/update ratio in the same runs × the pair ratio, set against the reference's 0.9
and 1.0 µs per prediction."""
import statistics as st, collections, sys
rows=[l.split() for l in sys.stdin if l.strip()]
d=collections.defaultdict(dict)
for tag,which,i,pu,lm,lp,nf,uu,ul in rows: d[(tag,int(i))][which]=tuple(map(float,(pu,lm,lp,uu,ul)))
anchor={'500x20':(1.01,0.9,1.4),'stream':(1.25,1.0,1.7)}
for tag in ['500x20','stream']:
    ks=[k for k in d if k[0]==tag]
    med=lambda f: st.median(f(k) for k in ks)
    for j,name in enumerate(['test-set predict_us','latency predict mean','latency predict p50']):
        r=med(lambda k: d[k]['new'][j]/d[k]['old'][j])
        # old's predict relative to its own test-loop update mean, same run
        po=med(lambda k: d[k]['old'][j]/d[k]['old'][3])
        est=anchor[tag][0]*po*r
        print(f"{tag} {name}: new {med(lambda k:d[k]['new'][j]):.3f} old {med(lambda k:d[k]['old'][j]):.3f} ratio {r:.3f}; old pred/upd {po:.3f} -> table-speed estimate {est:.3f} us = {anchor[tag][1]/est:.2f}x ref; direct {anchor[tag][1]/med(lambda k:d[k]['new'][j]):.2f}x")
    print(tag,'old update', round(med(lambda k:d[k]['old'][3]),3), 'new update', round(med(lambda k:d[k]['new'][3]),3))
