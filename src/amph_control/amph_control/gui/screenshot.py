"""Render the operator window offscreen with sample data into a PNG (for the README).

    QT_QPA_PLATFORM=offscreen python -m amph_control.gui.screenshot docs/img/gui.png

No ROS: the presenter and the window are fed the same values the node would pass on.
The camera view shows a synthetic palm-camera picture (a mug-like cylinder on a table).
"""

import argparse
import os
import sys

import numpy as np


def sample_frame(width=80, height=60):
    """Return a synthetic (height, width, 3) palm-camera picture: a red mug on a table."""
    y, x = np.mgrid[0:height, 0:width]
    img = np.zeros((height, width, 3), np.uint8)
    img[:] = (200, 190, 170)
    img[y > height * 0.62] = (120, 90, 60)
    mug = (np.abs(x - width * 0.5) < width * 0.17) & (y > height * 0.22) & (y < height * 0.8)
    img[mug] = (190, 40, 40)
    shade = mug & (x > width * 0.58)
    img[shade] = (150, 25, 25)
    handle = ((x - width * 0.70) ** 2 / 30 + (y - height * 0.5) ** 2 / 60 < 1.0) & ~mug
    ring = handle & ((x - width * 0.70) ** 2 / 12 + (y - height * 0.5) ** 2 / 25 > 1.0)
    img[ring] = (170, 35, 35)
    return img


def render(path):
    """Fill a window with sample state and save it to `path`; return (width, height)."""
    from amph_control.gui.model import GuiPresenter
    from amph_control.gui.widgets import OperatorWindow
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    window = OperatorWindow()
    presenter = GuiPresenter()
    window.show_frame(sample_frame())
    window.show_prediction(presenter.prediction_received(
        'cylindrical', [0.81, 0.06, 0.07, 0.02, 0.01, 0.03], 'v0003-adapt', 4.2))
    accuracy = [0.9, 0.85, 0.8, 0.7, 0.75, 0.8]
    text, line = presenter.model_received('v0003-adapt', 412, [], accuracy)
    window.show_model(text)
    window.add_feedback(line)
    presenter.retrain_requested('adapt')
    text, line = presenter.nlu_received('perform a cylindrical grasp', 'grasp', 'cylindrical',
                                        '', '', 0.97)
    window.show_nlu(text)
    window.add_feedback(line)
    window.add_feedback(presenter.grasp_pressed('cylindrical')[1])
    for state, message in (('grasping', 'cylindrical grasp (gui)'),
                           ('holding', 'holding (cylindrical)')):
        text, line = presenter.status_received(state, 'cylindrical', 'gui', message, True)
        window.add_feedback(line)
    window.show_status(text, 'cylindrical')
    view, line = presenter.retrain_finished(True, 'adapted', 'v0003-adapt', accuracy, 3.4)
    window.add_feedback(line)
    window.show_retrain(view)
    window.show()
    app.processEvents()
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    pixmap = window.grab()
    if not pixmap.save(path):
        raise OSError(f'cannot write {path}')
    window.close()
    return pixmap.width(), pixmap.height()


def main(argv=None):
    """Command line: the PNG path to write."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('out', help='PNG file to write')
    args = parser.parse_args(argv)
    os.environ.setdefault('QT_QPA_PLATFORM', 'offscreen')
    try:
        width, height = render(args.out)
    except OSError as exc:
        print(f'screenshot: {exc}', file=sys.stderr)
        return 1
    print(f'{args.out}: {width}x{height}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
