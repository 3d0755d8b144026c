//! URDF and ROS: a fixed `<joint>` with `<origin xyz rpy>`, and the `static_transform_publisher`
//! command lines of ROS 1 and ROS 2. Metres and radians; roll about x, pitch about y, yaw about
//! z, fixed axes: `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
//!
//! ROS 1's `tf2_ros static_transform_publisher` takes its angles positionally as
//! `yaw pitch roll` (ros/geometry2, tf2_ros/src/static_transform_broadcaster_program.cpp:
//! `quat.setRPY(roll, pitch, yaw)` from argv 4, 5, 6 = yaw, pitch, roll); ROS 2's takes named
//! `--roll --pitch --yaw` (ros2/geometry2, tf2_ros/src/static_transform_broadcaster_program.cpp).

use super::rotation::ZyxAngles;
use super::{comment_block, ExportFormat, ExportInput, ToolFrame};

fn rpy_and_metres(tool: &ToolFrame) -> ([f64; 3], [f64; 3]) {
    let a = ZyxAngles::from_matrix(&tool.r);
    let t = tool.p_mm / 1000.0;
    ([a.x, a.y, a.z], [t.x, t.y, t.z])
}

pub(super) fn render_urdf(input: &ExportInput, tool: &ToolFrame) -> String {
    let ([roll, pitch, yaw], [x, y, z]) = rpy_and_metres(tool);
    let notes = input.notes(ExportFormat::Urdf);
    let mut out = String::from("<!--\n");
    for n in &notes {
        // `--` may not appear inside an XML comment.
        out.push_str(&format!("  {}\n", n.replace("--", "- -")));
    }
    out.push_str("-->\n");
    let (parent, child) = (&input.target.parent_frame, &input.target.child_frame);
    out.push_str(&format!(
        "<joint name=\"{parent}_to_{child}\" type=\"fixed\">\n  <parent link=\"{parent}\"/>\n  <child link=\"{child}\"/>\n  <origin xyz=\"{x:.9} {y:.9} {z:.9}\" rpy=\"{roll:.12} {pitch:.12} {yaw:.12}\"/>\n</joint>\n"
    ));
    out
}

pub(super) fn render_ros1(input: &ExportInput, tool: &ToolFrame) -> String {
    let ([roll, pitch, yaw], [x, y, z]) = rpy_and_metres(tool);
    let mut out = comment_block("#", &input.notes(ExportFormat::Ros1));
    out.push_str("# arguments: x y z yaw pitch roll frame_id child_frame_id (metres, radians)\n");
    out.push_str(&format!(
        "rosrun tf2_ros static_transform_publisher {x:.9} {y:.9} {z:.9} {yaw:.12} {pitch:.12} {roll:.12} {} {}\n",
        input.target.parent_frame, input.target.child_frame
    ));
    out
}

pub(super) fn render_ros2(input: &ExportInput, tool: &ToolFrame) -> String {
    let ([roll, pitch, yaw], [x, y, z]) = rpy_and_metres(tool);
    let mut out = comment_block("#", &input.notes(ExportFormat::Ros2));
    out.push_str(&format!(
        "ros2 run tf2_ros static_transform_publisher --x {x:.9} --y {y:.9} --z {z:.9} --roll {roll:.12} --pitch {pitch:.12} --yaw {yaw:.12} --frame-id {} --child-frame-id {}\n",
        input.target.parent_frame, input.target.child_frame
    ));
    out
}
