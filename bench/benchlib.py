"""What every benchmark and experiment records the same way: the machine, the JSON file."""

import json
import os
import platform


def machine():
    """Describe the machine a figure came from (with its load: the runs share it)."""
    return {'processor': platform.processor() or platform.machine(), 'cpus': os.cpu_count(),
            'platform': platform.platform(), 'python': platform.python_version(),
            'load_average_1_5_15': [round(v, 2) for v in os.getloadavg()]}


def write_json(data, path, indent=1):
    """Write `data` to `path` (folders made as needed) and say so."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as stream:
        json.dump(data, stream, indent=indent)
    print(f'wrote {path}')


def save_figure(fig, path, dpi=80):
    """Lay out, write (folders made as needed) and close a matplotlib figure."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
