//! The state socket of every simple_message profile: the joint and status messages the
//! vendor's state server streams every `state_period` (each profile's own in its file), and
//! the link's end as the motion socket sees it.

use super::*;

pub(super) type SharedLinks = (Arc<Mutex<(u32, u32)>>, Arc<Mutex<VecDeque<QueuedPoint>>>);

pub(super) async fn serve_state(
    robot: MockRobot,
    config: MockSimpleMessageConfig,
    traj_mode: Arc<Mutex<bool>>,
    (links, queue): SharedLinks,
    stream: TcpStream,
) {
    lock(&links).1 += 1;
    serve_state_link(robot.clone(), config.clone(), traj_mode, stream).await;
    link_closed(&robot, config.profile, &links, &queue, false);
}

async fn serve_state_link(
    robot: MockRobot,
    config: MockSimpleMessageConfig,
    traj_mode: Arc<Mutex<bool>>,
    mut stream: TcpStream,
) {
    let mut drop_signal = robot.drop_signal();
    drop_signal.mark_unchanged();
    if config.profile == Profile::Staubli && !config.staubli_stream_start_delay.is_zero() {
        // `recvHeartbeat.pgx`: delay(1.0) before the feedback connection is flagged up.
        tokio::select! {
            _ = drop_signal.changed() => return,
            _ = tokio::time::sleep(config.staubli_stream_start_delay) => {}
        }
    }
    let mut tick = tokio::time::interval(config.state_period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut count: u64 = 0;
    loop {
        tokio::select! {
            _ = drop_signal.changed() => return,
            _ = tick.tick() => {}
        }
        let (silent, drop_now) = robot.with_state(|s| {
            let drop_now = s.script.drop_link_on == Some("STATE");
            if drop_now {
                s.script.drop_link_on = None;
            }
            (s.script.silent, drop_now)
        });
        if drop_now {
            return;
        }
        if silent {
            continue;
        }
        let joints = joints_rad_now(&robot);
        let messages = match config.profile {
            Profile::Abb => abb::state_messages(&robot, joints),
            Profile::Fanuc => fanuc::state_messages(&robot, joints),
            Profile::Motoman => motoman::state_messages(&robot, joints, *lock(&traj_mode)),
            Profile::Staubli => staubli::state_messages(&robot, joints, count),
        };
        count += 1;
        let mut out = BytesMut::new();
        for m in messages {
            let _ = m.encode(config.format).encode(config.format, &mut out);
        }
        if stream.write_all(&out).await.is_err() {
            return;
        }
    }
}
