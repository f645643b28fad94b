//! Tests of the pure parts of `dme bench ipc`: framing, ratios, tables, the plan, and the
//! peer command line.

use super::content::{checksum_words, intent_header, intent_words, wake_header, wake_words};
use super::report::{
    Latency, PeerRow, TickRow, fill_ratios, mb_per_s, parse_model_name, peer_table, shell_join,
    tick_table,
};
use super::uds::{
    AckMsg, FRAME_PREFIX, IntentMsg, MAX_FRAME, MapMsg, WakeMsg, decode_body, encode_frame,
    read_frame,
};
use super::*;
use clap::Parser;
use shared::msg::{IntentKind, WakeKind};
use std::io::Cursor;

fn no_check() -> Result<()> {
    Ok(())
}

#[track_caller]
fn round_trip<T>(msg: &T)
where
    T: bincode::Encode + bincode::Decode<()> + PartialEq + std::fmt::Debug,
{
    let mut frame = Vec::new();
    encode_frame(msg, &mut frame).expect("encodes");
    let len = u32::from_le_bytes(frame[..FRAME_PREFIX].try_into().expect("4 bytes")) as usize;
    assert_eq!(len, frame.len() - FRAME_PREFIX);
    let mut reader = Cursor::new(frame);
    let mut body = Vec::new();
    assert!(read_frame(&mut reader, &mut body, &mut no_check).expect("reads"));
    let back: T = decode_body(&body).expect("decodes");
    assert_eq!(&back, msg);
    // The stream is exhausted: a clean end of stream.
    assert!(!read_frame(&mut reader, &mut body, &mut no_check).expect("reads"));
}

#[test]
fn frames_round_trip_every_message() {
    let mut words = wake_words();
    super::content::stamp_wake_words(&mut words, 77);
    round_trip(&WakeMsg::new(&wake_header(77, WakeKind::Step), words));
    round_trip(&IntentMsg::new(
        &intent_header(77, 3, IntentKind::Commit),
        intent_words(3),
    ));
    let map = super::content::map_bytes(40_000);
    round_trip(&MapMsg::new(
        &super::content::peer_header(123_456_789, 5, map.len()),
        map,
    ));
    round_trip(&AckMsg {
        iteration: 5,
        one_way_ns: 4321,
        checksum: u64::MAX,
    });
}

#[test]
fn two_frames_in_a_stream_are_read_in_order() {
    let mut stream = Vec::new();
    let mut frame = Vec::new();
    for i in 0..2 {
        let ack = AckMsg {
            iteration: i,
            one_way_ns: 0,
            checksum: 0,
        };
        encode_frame(&ack, &mut frame).expect("encodes");
        stream.extend_from_slice(&frame);
    }
    let mut reader = Cursor::new(stream);
    let mut body = Vec::new();
    for i in 0..2 {
        assert!(read_frame(&mut reader, &mut body, &mut no_check).expect("reads"));
        let ack: AckMsg = decode_body(&body).expect("decodes");
        assert_eq!(ack.iteration, i);
    }
}

#[test]
fn truncated_and_oversized_frames_are_errors() {
    let mut frame = Vec::new();
    encode_frame(
        &AckMsg {
            iteration: 1,
            one_way_ns: 2,
            checksum: 3,
        },
        &mut frame,
    )
    .expect("encodes");
    let mut body = Vec::new();
    let cut = frame[..frame.len() - 1].to_vec();
    assert!(read_frame(&mut Cursor::new(cut), &mut body, &mut no_check).is_err());
    let half_prefix = frame[..2].to_vec();
    assert!(read_frame(&mut Cursor::new(half_prefix), &mut body, &mut no_check).is_err());
    let huge = ((MAX_FRAME + 1) as u32).to_le_bytes().to_vec();
    assert!(read_frame(&mut Cursor::new(huge), &mut body, &mut no_check).is_err());
    // A body with trailing garbage is refused.
    let mut padded = frame[FRAME_PREFIX..].to_vec();
    padded.push(0);
    assert!(decode_body::<AckMsg>(&padded).is_err());
}

#[test]
fn bincode_carries_a_byte_map_without_per_byte_overhead() {
    let map = super::content::map_bytes(1_000_000);
    let msg = MapMsg::new(&super::content::peer_header(1, 1, map.len()), map);
    let mut frame = Vec::new();
    encode_frame(&msg, &mut frame).expect("encodes");
    assert!(
        frame.len() < 1_000_000 + 64,
        "frame of {} bytes",
        frame.len()
    );
}

#[test]
fn wake_words_have_the_advertised_size_and_checksum_changes_with_the_tick() {
    let mut words = wake_words();
    assert_eq!(words.len(), super::content::WAKE_WORDS);
    let before = checksum_words(&words);
    super::content::stamp_wake_words(&mut words, 5);
    assert_ne!(checksum_words(&words), before);
}

fn latency(p50: f64) -> Latency {
    Latency {
        p50_us: p50,
        p99_us: p50 * 2.0,
        p999_us: p50 * 3.0,
        max_us: p50 * 10.0,
        mean_us: p50,
    }
}

fn tick_row(transport: Transport, wake: Wake, robots: usize, p50: f64) -> TickRow {
    TickRow {
        transport,
        wake,
        robots,
        iterations: 100,
        warmup: 10,
        rtt: latency(p50),
        wake_bytes: 832,
        intent_bytes: 480,
        link: None,
        ratio_vs_baseline: None,
    }
}

#[test]
fn ratios_compare_each_iceoryx2_row_with_the_baseline_of_its_group() {
    let mut rows = vec![
        tick_row(Transport::Iceoryx2, Wake::Event, 1, 50.0),
        tick_row(Transport::Iceoryx2, Wake::BusyPoll, 1, 2.0),
        tick_row(Transport::UdsBincode, Wake::Blocking, 1, 100.0),
        tick_row(Transport::Iceoryx2, Wake::Event, 4, 80.0),
        tick_row(Transport::UdsBincode, Wake::Blocking, 4, 40.0),
        tick_row(Transport::Iceoryx2, Wake::Event, 8, 80.0),
    ];
    fill_ratios(&mut rows);
    let ratios: Vec<Option<f64>> = rows.iter().map(|r| r.ratio_vs_baseline).collect();
    assert_eq!(
        ratios,
        vec![Some(2.0), Some(50.0), None, Some(0.5), None, None]
    );
}

#[test]
fn tick_table_has_a_header_and_one_line_per_row() {
    let mut rows = vec![
        tick_row(Transport::Iceoryx2, Wake::Event, 2, 81.234),
        tick_row(Transport::UdsBincode, Wake::Blocking, 2, 1234.5),
    ];
    fill_ratios(&mut rows);
    let table = tick_table(&rows);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0].starts_with("transport"));
    assert!(lines[0].contains("p99.9 us"));
    assert!(lines[1].starts_with("iceoryx2     event"), "{}", lines[1]);
    assert!(lines[1].contains("81.23"));
    assert!(lines[1].ends_with("15.20x               -"), "{}", lines[1]);
    assert!(lines[2].starts_with("uds-bincode  blocking"));
    assert!(lines[2].contains("1234"));
    assert!(lines[2].ends_with('-'));
}

#[test]
fn peer_table_shows_bandwidth() {
    let row = PeerRow {
        transport: Transport::Iceoryx2,
        wake: Wake::BusyPoll,
        bytes: 1_000_000,
        message_bytes: 1_000_056,
        wire_bytes: 1_000_056,
        link: Some(super::hosts::LinkBytes {
            out_per_round: 1_001_238.4,
            in_per_round: 841.0,
        }),
        iterations: 10,
        warmup: 1,
        rtt: latency(200.0),
        one_way_p50_us: 100.0,
        mb_per_s: mb_per_s(1_000_056, 100.0),
        ratio_vs_baseline: Some(4.0),
    };
    let table = peer_table(&[row]);
    let line = table.lines().nth(1).expect("one row");
    assert!(line.contains("busy-poll"));
    assert!(line.contains("10000.6"), "{line}");
    assert!(line.contains(" 4.00x "), "{line}");
    assert!(
        line.ends_with(" 1001238/841"),
        "the link's bytes out/in: {line}"
    );
}

#[test]
fn bandwidth_is_bytes_per_microsecond() {
    assert_eq!(mb_per_s(1_000_000, 250.0), 4000.0);
    assert_eq!(mb_per_s(56, 0.0), 0.0);
}

#[test]
fn json_rows_have_the_documented_keys() {
    let mut rows = vec![
        tick_row(Transport::Iceoryx2, Wake::BusyPoll, 1, 2.0),
        tick_row(Transport::UdsBincode, Wake::Blocking, 1, 100.0),
    ];
    fill_ratios(&mut rows);
    let v = serde_json::to_value(&rows).expect("serialises");
    assert_eq!(v[0]["transport"], "iceoryx2");
    assert_eq!(v[0]["wake"], "busy-poll");
    assert_eq!(v[0]["robots"], 1);
    assert_eq!(v[0]["ratio_vs_baseline"], 50.0);
    assert_eq!(v[1]["transport"], "uds-bincode");
    assert_eq!(v[1]["wake"], "blocking");
    assert!(v[1]["ratio_vs_baseline"].is_null());
    for key in ["iterations", "p50_us", "p99_us", "p999_us", "max_us"] {
        assert!(v[0][key].is_number(), "{key}");
    }
}

#[test]
fn model_name_is_read_from_cpuinfo() {
    let cpuinfo = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel name\t: Intel(R) Xeon(R) \
                   Processor\nprocessor\t: 1\nmodel name\t: other\n";
    assert_eq!(
        parse_model_name(cpuinfo).as_deref(),
        Some("Intel(R) Xeon(R) Processor")
    );
    assert_eq!(parse_model_name("processor : 0\n"), None);
}

#[test]
fn command_lines_are_quoted_where_a_shell_would_split() {
    let args: Vec<String> = [
        "dme",
        "bench",
        "ipc",
        "--robots",
        "1,2",
        "--out",
        "my file.json",
    ]
    .map(String::from)
    .to_vec();
    assert_eq!(
        shell_join(&args),
        "dme bench ipc --robots 1,2 --out 'my file.json'"
    );
}

#[derive(Debug, Parser)]
struct PeerCli {
    #[command(flatten)]
    args: BenchPeerArgs,
}

#[derive(Debug, Parser)]
struct IpcCli {
    #[command(flatten)]
    args: BenchIpcArgs,
}

#[test]
fn peer_arguments_parse_back_from_their_command_line() {
    let args = BenchPeerArgs {
        run_id: "r1x0t5".into(),
        role: PeerRole::MapReceiver,
        transport: Transport::UdsBincode,
        wake: Wake::Blocking,
        group: "p7".into(),
        index: 3,
        parent_pid: 4242,
    };
    let cli = PeerCli::try_parse_from(std::iter::once("peer".to_string()).chain(args.to_cli()))
        .expect("parses");
    assert_eq!(cli.args, args);
}

fn plan(argv: &[&str], cores: usize) -> Plan {
    let cli =
        IpcCli::try_parse_from(std::iter::once("ipc").chain(argv.iter().copied())).expect("parses");
    Plan::new(&cli.args, cores).expect("valid")
}

#[test]
fn quick_plan_is_small_and_flags_override_it() {
    let quick = plan(&["--quick"], 2);
    assert_eq!(quick.robots, vec![1, 2, 4]);
    assert_eq!(quick.sizes, vec![56, 40_000, 1_000_000]);
    assert_eq!(
        quick.tick_counts(),
        Counts {
            warmup: 50,
            iters: 300
        }
    );
    assert_eq!(quick.peer_counts(1_000_000).iters, 300);
    let custom = plan(
        &[
            "--quick", "--robots", "3", "--iters", "1000", "--warmup", "7",
        ],
        2,
    );
    assert_eq!(custom.robots, vec![3]);
    assert_eq!(
        custom.tick_counts(),
        Counts {
            warmup: 7,
            iters: 1000
        }
    );
}

#[test]
fn default_plan_scales_peer_iterations_with_size() {
    let p = plan(&[], 2);
    assert_eq!(p.robots, vec![1, 2, 4, 8, 16]);
    let expected = Counts {
        warmup: 2000,
        iters: 20_000,
    };
    assert_eq!(p.tick_counts(), expected);
    assert_eq!(p.peer_counts(56).iters, 20_000);
    assert_eq!(p.peer_counts(1_000_000).iters, 5000);
    assert_eq!(p.peer_counts(10_000_000).iters, 1000);
}

#[test]
fn busy_poll_runs_only_where_the_spinners_fit() {
    let p = plan(&[], 2);
    let (cases, skipped) = p.tick_cases();
    let busy: Vec<usize> = cases
        .iter()
        .filter(|c| c.wake == Wake::BusyPoll)
        .map(|c| c.size)
        .collect();
    assert_eq!(busy, vec![1]);
    assert_eq!(skipped.len(), 1);
    assert!(skipped[0].contains("N = 2, 4, 8, 16"), "{}", skipped[0]);
    let many_cores = plan(&[], 8);
    let busy = many_cores.tick_cases().0;
    assert_eq!(busy.iter().filter(|c| c.wake == Wake::BusyPoll).count(), 3);
    let none = plan(&["--no-busy-poll", "--part", "peer"], 2);
    assert!(none.peer_cases().0.iter().all(|c| c.wake != Wake::BusyPoll));
    assert!(!none.tick);
}

#[test]
fn invalid_lists_are_refused() {
    for argv in [
        &["--robots", "0"][..],
        &["--sizes", "99999999"],
        &["--iters", "0"],
    ] {
        let cli = IpcCli::try_parse_from(std::iter::once("ipc").chain(argv.iter().copied()))
            .expect("parses");
        assert!(Plan::new(&cli.args, 2).is_err(), "{argv:?}");
    }
}
