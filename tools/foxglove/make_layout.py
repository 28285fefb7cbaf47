"""Write docs/foxglove_layout.json, the Foxglove layout for the excavator's graph and bags.

    .venv/bin/python tools/foxglove/make_layout.py [OUT]     (default: docs/foxglove_layout.json)

Each panel's configuration is built with foxglove-sdk's own layout types (foxglove.layouts, the
same package as the bridge's server, pinned in requirements.txt), so that its field names are
the app's. The file is the format the app imports (Layouts, Import from file): panels by id in
`configById` and their arrangement in `layout`, a tree of splits. tests/test_foxglove_decoders.py
checks that the file is this script's output and that its topics are the graph's.

Left, the 3-D view in base_link: the robot model from /robot_description posed by /tf, the two
laser scans, the markers (perceived truck and bed, dump goal, planned and executed paths), the
stereo point cloud and the perceived truck pose. Right, the two stereo images above two plots:
control's tracking error and where the payload's particles are.
"""
import json
from pathlib import Path
import sys

import foxglove.layouts as fl

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / 'docs' / 'foxglove_layout.json'
FRAME = 'base_link'

# The topics the layout shows, with the types the panels expect (docs/ARCHITECTURE.md, GRAPH.md).
TOPICS = {
    '/robot_description': 'std_msgs/msg/String',
    '/scan/upper': 'sensor_msgs/msg/LaserScan',
    '/scan/lower': 'sensor_msgs/msg/LaserScan',
    '/visualization/markers': 'visualization_msgs/msg/MarkerArray',
    '/stereo/points': 'sensor_msgs/msg/PointCloud2',
    '/truck/pose': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    '/stereo/left/image_raw': 'sensor_msgs/msg/Image',
    '/stereo/right/image_raw': 'sensor_msgs/msg/Image',
    '/stereo/left/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/stereo/right/camera_info': 'sensor_msgs/msg/CameraInfo',
    '/control/status': 'excavator_interfaces/msg/ControlStatus',
    '/sim/payload': 'excavator_interfaces/msg/PayloadStatus',
}
THREE_D = '3D!excavator'
LEFT_IMAGE = 'Image!stereo_left'
RIGHT_IMAGE = 'Image!stereo_right'
TRACKING_PLOT = 'Plot!tracking_error'
PAYLOAD_PLOT = 'Plot!payload'


def _config(model) -> dict:
    """A foxglove.layouts config as the app stores it (unset fields left out)."""
    return json.loads(model.to_json())


def three_d() -> dict:
    return _config(fl.ThreeDeeConfig(
        follow_tf=FRAME,
        camera_state=fl.ThreeDeeCameraState(distance=22.0, perspective=True, phi=55.0,
                                            theta_offset=-60.0, target_offset=(2.0, 2.0, 0.0)),
        layers={
            'grid': fl.BaseRendererGridLayerSettings(frame_id=FRAME, size=30.0, divisions=30,
                                                     label='Ground (1 m)', order=1),
            'robot': fl.BaseRendererUrdfLayerSettings(source_type='topic',
                                                      topic='/robot_description',
                                                      display_mode='visual', label='Excavator',
                                                      order=2),
        },
        topics={
            '/scan/upper': fl.BaseRendererLaserScanTopicSettings(
                visible=True, point_size=4, color_mode='flat', flat_color='#ff5a36'),
            '/scan/lower': fl.BaseRendererLaserScanTopicSettings(
                visible=True, point_size=4, color_mode='flat', flat_color='#36c5ff'),
            '/visualization/markers': fl.BaseRendererRosMarkerTopicSettings(visible=True),
            '/stereo/points': fl.BaseRendererPointCloudTopicSettings(
                visible=True, point_size=2, color_mode='colormap', color_map='turbo',
                color_field='z'),
            '/truck/pose': fl.BaseRendererPoseTopicSettings(visible=True),
        },
    ))


def image(topic: str, info: str) -> dict:
    return _config(fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=topic,
                                                                calibration_topic=info)))


def plot(title: str, series) -> dict:
    cfg = _config(fl.PlotConfig(
        paths=[fl.PlotSeries(value=value, label=label, enabled=True,
                             timestamp_method='headerStamp') for value, label in series],
        show_legend=True, legend_display='top', x_axis_val='timestamp',
        following_view_width=30.0))
    cfg['title'] = title
    return cfg


def layout() -> dict:
    status = '/control/status.tracking_error'
    config = {
        THREE_D: three_d(),
        LEFT_IMAGE: image('/stereo/left/image_raw', '/stereo/left/camera_info'),
        RIGHT_IMAGE: image('/stereo/right/image_raw', '/stereo/right/camera_info'),
        TRACKING_PLOT: plot('Tracking error: reference minus measured [m], [rad]', [
            (f'{status}[0]', 'x [m]'), (f'{status}[1]', 'y [m]'), (f'{status}[2]', 'z [m]'),
            (f'{status}[3]', 'q [rad]')]),
        PAYLOAD_PLOT: plot('Payload: particles by place', [
            ('/sim/payload.in_bucket', 'in the bucket'),
            ('/sim/payload.in_truck', 'in the truck bed'),
            ('/sim/payload.spilled', 'spilled'),
            ('/sim/payload.in_flight', 'in flight')]),
    }
    return {
        'configById': config,
        'globalVariables': {},
        'userNodes': {},
        'playbackConfig': {'speed': 1.0},
        'layout': {
            'direction': 'row', 'splitPercentage': 60, 'first': THREE_D,
            'second': {
                'direction': 'column', 'splitPercentage': 40,
                'first': {'direction': 'row', 'first': LEFT_IMAGE, 'second': RIGHT_IMAGE},
                'second': {'direction': 'column', 'first': TRACKING_PLOT,
                           'second': PAYLOAD_PLOT},
            },
        },
    }


def referenced(data: dict) -> dict:
    """What a layout refers to: {'topics': set of topic names, 'fields': {(topic, field)}}."""
    topics, fields = set(), set()
    for panel in data['configById'].values():
        topics |= set(panel.get('topics', {}))
        topics |= {layer['topic'] for layer in panel.get('layers', {}).values()
                   if layer.get('sourceType') == 'topic'}
        mode = panel.get('imageMode', {})
        topics |= {mode[k] for k in ('imageTopic', 'calibrationTopic') if k in mode}
        for series in panel.get('paths', []):
            topic, _, path = series['value'].partition('.')
            topics.add(topic)
            fields.add((topic, path.split('[')[0]))
    return {'topics': topics, 'fields': fields}


def text() -> str:
    return json.dumps(layout(), indent=2) + '\n'


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else OUT
    out.write_text(text())
    print(f'make_layout: wrote {out}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
