"""Markdown table of right-stance heel-strike speeds from q4_results.json. Run: python3 q4_md.py"""
import json
R = json.load(open('q4_results.json'))
ks = ['cd_raw', 'cd_bw6', 'cd_bw8', 'cd_bw10', 'cd_bw12', 'cd_bw15', 'spline_t0', 'pre6_quad']
print('| stance | var | ' + ' | '.join(ks) + ' |'); print('|' + '---|' * (len(ks) + 2))
for r in R:
    if r['side'] != 'R' or r['var'] not in ('knee', 'ankle', 'pelvis_vy'): continue
    f = '%.2f' if r['var'] == 'pelvis_vy' else '%.0f'
    tag = f"{r['subject'][-2:]} R{r['n']} {r['onset']:.3f}" + (' (edge)' if r['edge'] else '')
    print(f"| {tag} | {r['var']} | " + ' | '.join((f % r[k]) if k in r and r[k] == r[k] else '–' for k in ks) + ' |')
