"""Camera node: frames from a device, video file or image folder on /camera/image_raw."""

import math

from amph_common.node_main import run_node
from rclpy.node import Node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from amph_perception.vision.camera import FrameSource
from amph_perception.vision.ros_convert import rgb_to_msg


class CameraNode(Node):
    """Publish camera frames at a fixed rate; reconnect when the source is absent or lost."""

    def __init__(self, **kwargs):
        """Declare parameters, open the source (or schedule reconnects) and start the timer."""
        super().__init__('camera_node', **kwargs)

        def param(name, default, text):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text)).value
        source = param('source', '0', 'camera device index, V4L2 path (/dev/video0), '
                       'video file, or folder of images')
        self.rate = float(param('rate', 15.0, 'frames published per second'))
        self.frame_id = param('frame_id', 'palm_camera', 'frame_id of published images')
        width = param('width', 0, 'requested capture width in pixels (0 = device default)')
        height = param('height', 0, 'requested capture height in pixels (0 = device default)')
        loop = param('loop', True, 'restart video files and folders at their end')
        self.reconnect_s = float(param('reconnect_period', 2.0,
                                       'seconds between reconnect attempts'))
        topic = param('topic', '/camera/image_raw', 'image topic')
        # `not` and the bound: NaN stopped the node ("cannot convert float NaN to integer")
        # and infinity made a zero-period timer that spun a core
        if not 0 < self.rate < math.inf:
            self.get_logger().error(f'rate must be finite and > 0 (got {self.rate}); '
                                    'using 15')
            self.rate = 15.0
        if not 0 <= self.reconnect_s < math.inf:
            self.get_logger().error('reconnect_period must be finite and >= 0 (got '
                                    f'{self.reconnect_s}); using 2')
            self.reconnect_s = 2.0
        self.source = FrameSource(source, loop=loop, width=width, height=height)
        self.pub = self.create_publisher(Image, topic, qos_profile_sensor_data)
        self.published = 0
        self._next_try = 0.0
        self._ended = False
        self.timer = self.create_timer(1.0 / self.rate, self._tick)

    def _now_s(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _try_open(self):
        if self._now_s() < self._next_try:
            return False
        self._next_try = self._now_s() + self.reconnect_s
        try:
            self.source.open()
        except OSError as exc:
            self.get_logger().error(f'{exc}; retrying every {self.reconnect_s:g} s',
                                    throttle_duration_sec=10.0)
            return False
        self.get_logger().info(f'camera source {self.source.source} open ({self.source.kind})')
        return True

    def _tick(self):
        if self._ended:
            return
        if not self.source.is_open and not self._try_open():
            return
        try:
            rgb = self.source.read()
        except EOFError as exc:
            self.get_logger().info(f'{exc}; stopping')
            self._ended = True
            self.source.close()
            return
        except OSError as exc:
            self.get_logger().error(f'{exc}; reconnecting', throttle_duration_sec=10.0)
            self.source.close()
            self._next_try = self._now_s() + self.reconnect_s
            return
        msg = rgb_to_msg(rgb)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.frame_id
        self.pub.publish(msg)
        self.published += 1

    def destroy_node(self):
        """Release the camera."""
        self.source.close()
        return super().destroy_node()


def main(args=None):
    """Run the camera node."""
    return run_node(CameraNode, 'camera_node', args=args)
