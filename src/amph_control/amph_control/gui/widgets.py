"""The operator's touchscreen window (PySide6), laid out for a 7-inch 800x480 screen.

Only drawing and button signals live here: the presenter (model.py) decides what is shown
and sent, the node (gui_node.py) talks to ROS. Call every method on the Qt thread.

Left: the live palm-camera view (a placeholder without a camera), the prediction with its
six probabilities, the hand's state, the last NLU result and the model version.
Right: six grasp buttons, OPEN / STOP / POWER DOWN, the read-only feedback box, a text box
for sentences and the retrain buttons with their progress.
"""

from amph_common import GRASPS
import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QFont, QImage, QPixmap
from PySide6.QtWidgets import (
    QGridLayout, QHBoxLayout, QLabel, QLineEdit, QPlainTextEdit, QProgressBar, QPushButton,
    QSizePolicy, QVBoxLayout, QWidget)

#: Screen of the forearm-mounted touchscreen.
SCREEN_SIZE = (800, 480)
#: Size of the live camera view (the image is scaled into it, aspect kept).
VIEW_SIZE = (320, 240)
#: Smallest height of a touch target, in pixels (about 11 mm on a 7-inch 800x480 screen).
TOUCH_HEIGHT = 60

_GRASP_STYLE = ('QPushButton {font-size: 17px; font-weight: bold; border-radius: 8px;'
                ' background: #dfe8f3; border: 2px solid #6b8db5;}'
                ' QPushButton:pressed {background: #9fbbe0;}'
                ' QPushButton[active="true"] {background: #7fb07f; border-color: #2f6b2f;}')
_ACTION_STYLES = {
    'open': 'background: #e8f3df; border: 2px solid #6fa35a;',
    'stop': 'background: #d9342b; color: white; border: 2px solid #7a1510;',
    'power_down': 'background: #3b3b3b; color: white; border: 2px solid #111;',
}
_ACTION_LABELS = {'open': 'OPEN', 'stop': 'STOP', 'power_down': 'POWER\nDOWN'}


class OperatorWindow(QWidget):
    """The GUI's single window; emits what the wearer pressed, shows what it is told."""

    #: A grasp button was pressed: the grasp's name.
    graspPressed = Signal(str)
    #: OPEN, STOP or POWER DOWN was pressed: open, stop or power_down.
    actionPressed = Signal(str)
    #: A sentence was sent from the text box.
    textSubmitted = Signal(str)
    #: A retrain button was pressed: adapt or full.
    retrainPressed = Signal(str)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setWindowTitle('AMPH hand')
        self.setObjectName('operator_window')
        self.resize(*SCREEN_SIZE)
        self.setMinimumSize(*SCREEN_SIZE)
        self.grasp_buttons = {}
        self.action_buttons = {}
        self.prob_bars = {}
        self._last_frame = None

        root = QHBoxLayout(self)
        root.setContentsMargins(6, 6, 6, 6)
        root.setSpacing(8)
        root.addLayout(self._build_left(), 0)
        root.addLayout(self._build_right(), 1)
        self.show_placeholder('No camera')

    # ---- layout ----------------------------------------------------------------------------

    def _build_left(self):
        left = QVBoxLayout()
        left.setSpacing(3)
        self.camera = QLabel(objectName='camera')
        self.camera.setFixedSize(*VIEW_SIZE)
        self.camera.setAlignment(Qt.AlignCenter)
        self.camera.setStyleSheet('background: #202020; color: #d0d0d0; font-size: 18px;')
        left.addWidget(self.camera)
        self.camera_note = QLabel('', objectName='camera_note')
        self.camera_note.setStyleSheet('color: #a02020; font-size: 11px;')
        self.camera_note.setFixedWidth(VIEW_SIZE[0])
        left.addWidget(self.camera_note)

        self.prediction = QLabel('Prediction: none yet', objectName='prediction')
        self.prediction.setStyleSheet('font-size: 15px; font-weight: bold;')
        self.prediction.setFixedWidth(VIEW_SIZE[0])
        left.addWidget(self.prediction)
        grid = QGridLayout()
        grid.setVerticalSpacing(1)
        for row, grasp in enumerate(GRASPS):
            name = QLabel(grasp)
            name.setStyleSheet('font-size: 12px;')
            bar = QProgressBar(objectName=f'prob_{grasp}')
            bar.setRange(0, 100)
            bar.setValue(0)
            bar.setFixedHeight(14)
            bar.setFormat('%p%')
            bar.setStyleSheet('QProgressBar {font-size: 10px; text-align: center;}')
            grid.addWidget(name, row, 0)
            grid.addWidget(bar, row, 1)
            self.prob_bars[grasp] = bar
        left.addLayout(grid)

        self.status = QLabel('Hand: no status yet', objectName='status')
        self.status.setStyleSheet('font-size: 15px; font-weight: bold; color: #1d3f6e;')
        self.status.setWordWrap(True)
        self.status.setFixedWidth(VIEW_SIZE[0])
        left.addWidget(self.status)
        self.nlu = QLabel('', objectName='nlu')
        self.nlu.setStyleSheet('font-size: 12px;')
        self.nlu.setWordWrap(True)
        self.nlu.setFixedWidth(VIEW_SIZE[0])
        left.addWidget(self.nlu)
        self.model = QLabel('Model: none received', objectName='model')
        self.model.setStyleSheet('font-size: 12px; color: #505050;')
        self.model.setWordWrap(True)
        self.model.setFixedWidth(VIEW_SIZE[0])
        left.addWidget(self.model)
        left.addStretch(1)
        return left

    def _build_right(self):
        right = QVBoxLayout()
        right.setSpacing(6)
        grid = QGridLayout()
        grid.setSpacing(6)
        for i, grasp in enumerate(GRASPS):
            button = self._touch_button(grasp.capitalize(), f'grasp_{grasp}')
            button.setStyleSheet(_GRASP_STYLE)
            button.clicked.connect(lambda _=False, g=grasp: self.graspPressed.emit(g))
            grid.addWidget(button, i // 3, i % 3)
            self.grasp_buttons[grasp] = button
        right.addLayout(grid)

        actions = QHBoxLayout()
        actions.setSpacing(6)
        for action in ('open', 'stop', 'power_down'):
            button = self._touch_button(_ACTION_LABELS[action], action)
            button.setStyleSheet('QPushButton {font-size: 17px; font-weight: bold; '
                                 'border-radius: 8px; ' + _ACTION_STYLES[action] + '}')
            button.clicked.connect(lambda _=False, a=action: self.actionPressed.emit(a))
            actions.addWidget(button)
            self.action_buttons[action] = button
        right.addLayout(actions)

        self.feedback = QPlainTextEdit(objectName='feedback')
        self.feedback.setReadOnly(True)
        self.feedback.setMaximumBlockCount(200)
        self.feedback.setFocusPolicy(Qt.NoFocus)
        self.feedback.setStyleSheet('font-size: 13px; background: #fbfbf4;')
        right.addWidget(self.feedback, 1)

        text_row = QHBoxLayout()
        self.text_input = QLineEdit(objectName='text_input')
        self.text_input.setPlaceholderText('Say it in words: "perform a tripod grasp"')
        self.text_input.setMinimumHeight(48)
        self.text_input.setFont(QFont(self.text_input.font().family(), 13))
        self.text_input.returnPressed.connect(self._submit_text)
        text_row.addWidget(self.text_input, 1)
        self.send = self._touch_button('Send', 'send', height=48)
        self.send.setMinimumWidth(80)
        self.send.clicked.connect(self._submit_text)
        text_row.addWidget(self.send)
        right.addLayout(text_row)

        retrain = QHBoxLayout()
        self.retrain_buttons = {}
        for mode, label in (('adapt', 'Adapt model'), ('full', 'Retrain all')):
            button = self._touch_button(label, f'retrain_{mode}', height=48)
            button.setMinimumWidth(110)
            button.clicked.connect(lambda _=False, m=mode: self.retrainPressed.emit(m))
            retrain.addWidget(button)
            self.retrain_buttons[mode] = button
        self.retrain_progress = QProgressBar(objectName='retrain_progress')
        self.retrain_progress.setRange(0, 1)
        self.retrain_progress.setValue(0)
        self.retrain_progress.setTextVisible(True)
        self.retrain_progress.setFormat('No retraining yet')
        self.retrain_progress.setMinimumHeight(48)
        retrain.addWidget(self.retrain_progress, 1)
        right.addLayout(retrain)
        return right

    def _touch_button(self, text, name, height=TOUCH_HEIGHT):
        button = QPushButton(text, objectName=name)
        button.setMinimumHeight(height)
        button.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Fixed)
        button.setFocusPolicy(Qt.NoFocus)
        return button

    def _submit_text(self):
        text = self.text_input.text()
        self.text_input.clear()
        self.textSubmitted.emit(text)

    # ---- what is shown ---------------------------------------------------------------------

    def show_frame(self, rgb):
        """Show an (h, w, 3) uint8 RGB image scaled into the camera view."""
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        height, width = rgb.shape[:2]
        image = QImage(rgb.data, width, height, 3 * width, QImage.Format_RGB888).copy()
        pixmap = QPixmap.fromImage(image).scaled(
            self.camera.size(), Qt.KeepAspectRatio, Qt.FastTransformation)
        self.camera.setPixmap(pixmap)
        self._last_frame = (width, height)
        self.camera_note.setText('')

    def show_placeholder(self, text):
        """Replace the camera view by a placeholder text (no camera, camera silent)."""
        self.camera.clear()
        self.camera.setText(text)
        self._last_frame = None

    def has_frame(self):
        """Return (width, height) of the image on show, or None for the placeholder."""
        return self._last_frame

    def show_camera_error(self, text):
        """Show a one-line camera problem under the view (the last good frame stays)."""
        self.camera_note.setText(text)

    def show_prediction(self, view):
        """Show a model.PredictionView: the decision and the six probability bars."""
        self.prediction.setText(view.text)
        for grasp, prob in zip(GRASPS, view.posteriors):
            self.prob_bars[grasp].setValue(int(round(max(0.0, min(1.0, prob)) * 100)))

    def show_status(self, text, active_grasp=''):
        """Show the hand's state and highlight the button of the grasp it executes."""
        self.status.setText(text)
        for grasp, button in self.grasp_buttons.items():
            active = 'true' if grasp == active_grasp else 'false'
            if button.property('active') != active:
                button.setProperty('active', active)
                button.style().unpolish(button)
                button.style().polish(button)

    def show_nlu(self, text):
        """Show the last language result."""
        self.nlu.setText(text)

    def show_model(self, text):
        """Show the model in use."""
        self.model.setText(text)

    def show_retrain(self, view):
        """Show a model.RetrainView: a busy bar with elapsed time, or the result."""
        if view.busy:
            self.retrain_progress.setRange(0, 0)
        else:
            self.retrain_progress.setRange(0, 1)
            self.retrain_progress.setValue(1 if view.text else 0)
        self.retrain_progress.setFormat(view.text or 'No retraining yet')
        for button in self.retrain_buttons.values():
            button.setEnabled(not view.busy)

    def add_feedback(self, line):
        """Append a line to the read-only feedback box and keep it scrolled to the end."""
        if line:
            self.feedback.appendPlainText(line)
            bar = self.feedback.verticalScrollBar()
            bar.setValue(bar.maximum())

    def feedback_text(self):
        """Return the feedback box's whole text."""
        return self.feedback.toPlainText()
