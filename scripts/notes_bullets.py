#!/usr/bin/env python3
"""Rewrites the per-cell bullets of results/NOTES.md from the committed summaries.

For every Table 3 / Table 4 row with a paper value, each cell (Goal, RNI, Overall) more than 0.05
from the paper gets a bullet `ours X, paper Y: <kind of gap>` measured against the row's reference, by kind:
its exact-learning limit or bound (ceiling_mean in results/table{3,4}_summary.csv), the tabular
limit 1.0 of a value-based head, or "no limit known". The hand-written paragraph of each row
(`- ROW: ...`) is kept; a row that newly needs one gets "TODO" (tests/notes.rs then fails until
it is written). Paper values are parsed from src/lab/tables.rs. Usage: scripts/notes_bullets.py
"""
import csv, os, re
root=os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '')
src=open(root+'src/lab/tables.rs').read()
paper={}
pair={}
for m in re.finditer(r'row\("([^"]+)", "([^"]+)", "([^"]+)", \(([-0-9.]+), ([-0-9.]+), ([-0-9.]+),', src):
    paper[m.group(1)]=(float(m.group(4)),float(m.group(5)),float(m.group(6)))
    pair[m.group(1)]=(m.group(2),m.group(3))
def value_based(label):
    """A value-based head (src/lab/report.rs `value_based`): its limit is the tabular optimum."""
    learner,inference=pair[label]
    return inference=='rl' or (inference=='native' and learner in ('wm','dqn','gcrl'))
def limit_word(label):
    """`bound` for a ceiling tested to bound the row (report.rs `ceiling_kind`), else `exact-learning limit`."""
    return 'bound' if pair[label]==('pvf','native') else 'exact-learning limit'
def order(table):
    a=src.index('pub static TABLE%d' % table); b=src.index('];',a)
    labels=re.findall(r'row\("([^"]+)"', src[a:b])
    return labels
notes=open(root+'results/NOTES.md').read()
head=notes[:notes.index('## Table 3')]
tail=notes[notes.index('## Beyond the paper'):]
paras={}
cur=None
for sec in ['## Table 3','## Table 4']:
    a=notes.index(sec); b=notes.index('\n## ',a+3)
    for line in notes[a:b].splitlines():
        m=re.match(r'^- ([^:]+?): (.*)$', line)
        if m: paras[(sec,m.group(1))]=m.group(2)
out=head
for t,sec in [(3,'## Table 3'),(4,'## Table 4')]:
    s={}
    for r in csv.DictReader(open(root+'results/table%d_summary.csv'%t)):
        s[(r['row'],r['suite'])]=r
    out+=sec+'\n\n'
    for label in order(t):
        if label not in paper: continue
        acc=[];ceil=[]
        for suite in ['goal','rni']:
            r=s[(label,suite)]
            acc.append(float(r['accuracy_mean']) if r['status']=='ok' else 0.0)
            ceil.append(float(r['ceiling_mean']) if r['ceiling_mean'] else None)
        ov=(acc[0]+acc[1])/2
        cov=(ceil[0]+ceil[1])/2 if ceil[0] is not None and ceil[1] is not None else None
        pg,pr,po=paper[label]
        bullets=[]
        native_note=' of the native row' if label in ('FB+FF','PSM+FF') else ''
        for cell,ours,p,c in [('Goal',acc[0],pg,ceil[0]),('RNI',acc[1],pr,ceil[1]),('Overall',ov,po,cov)]:
            if abs(ours-p)<=0.05: continue
            if c is not None:
                ref='%s %.3f%s' % (limit_word(label),c,native_note)
            elif value_based(label):
                ref='value-based: the tabular limit is 1.000'
            else:
                ref='no limit known'
            if ours>p:
                kind='the paper is below our learner (%s)' % ref
            elif c is None:
                kind='training or assumption (%s, learned %.3f)' % (ref,ours) if not value_based(label) else 'training (%s, learned %.3f)' % (ref,ours)
            elif c < p-0.05:
                kind='assumption (%s) and training (learned %.3f)' % (ref,ours) if c-ours>0.05 else 'assumption (%s)' % ref
            else:
                kind='training (%s, learned %.3f)' % (ref,ours)
            bullets.append('  - **%s %s**: ours %.3f, paper %.3f: %s.' % (label,cell,ours,p,kind))
        if not bullets: continue
        para=paras.get((sec,label),'TODO')
        out+='- %s: %s\n%s\n\n' % (label, para, '\n'.join(bullets))
out=out.rstrip('\n')+'\n\n'+tail
open(root+'results/NOTES.md','w').write(out)
