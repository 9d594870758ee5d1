# Small valid ULog seeds for the `ulog` target, cut down from the real logs with pyulog:
#   /root/.cache/sysid-oracles/bin/python ulog_seeds.py corpus/ulog
# (a few topics, 30 samples each, 5 parameters; nested and multi-instance topics kept).
import sys, os, io
from pyulog import ULog
out = sys.argv[1]
os.makedirs(out, exist_ok=True)
for f in sorted(os.listdir('/work/shared/data/logs/px4')):
    u = ULog('/work/shared/data/logs/px4/' + f)
    # keep a few topics, including nested and multi-instance ones, and only their formats
    names = sorted({d.name for d in u.data_list}, key=lambda n: -len([x for x in u.data_list if x.name == n]))[:2]
    for want in ('vehicle_status', 'position_setpoint_triplet', 'esc_status', 'sensor_combined'):
        if any(d.name == want for d in u.data_list): names.append(want)
    keep = [d for d in u.data_list if d.name in names]
    for d in keep:
        n = min(len(d.data['timestamp']), 30)
        d.data = {k: v[:n] for k, v in d.data.items()}
    u._data_list = keep
    need = set()
    def add(t):
        if t in need or t not in u._message_formats: return
        need.add(t)
        for (ty, _, _) in u._message_formats[t].fields: add(ty)
    for d in keep: add(d.name)
    u._message_formats = {k: v for k, v in u._message_formats.items() if k in need}
    u._initial_parameters = dict(list(u._initial_parameters.items())[:5])
    u._changed_parameters = u._changed_parameters[:2]
    u._default_parameters = {k: dict(list(v.items())[:3]) for k, v in u._default_parameters.items()}
    u._msg_info_multiple_dict = {k: [[x[:200] if isinstance(x, (str, bytes)) else x for x in g] for g in v[:2]] for k, v in list(u._msg_info_multiple_dict.items())[:2]}
    u._logged_messages = u._logged_messages[:3]
    b = io.BytesIO(); u.write_ulog(b)
    open(os.path.join(out, f), 'wb').write(b.getvalue())
    print(f, len(b.getvalue()), names)
