//! Hand-built payloads: ROS 1, CDR in both byte orders, XCDR2 and delimited CDR2.
#![allow(clippy::unwrap_used)]

use rosmsg::grammar::Dialect;
use rosmsg::{DecodeError, Encoding, Plan, SchemaError, Value};

/// A CDR writer that aligns like the spec says (the test's own encoder, independent of the crate).
struct Cdr {
    buf: Vec<u8>,
    be: bool,
    max_align: usize,
}

impl Cdr {
    fn new(id: u16) -> Cdr {
        let be = id & 1 == 0;
        let xcdr2 = id >= 6;
        let mut buf = id.to_be_bytes().to_vec();
        buf.extend([0, 0]);
        Cdr { buf, be, max_align: if xcdr2 { 4 } else { 8 } }
    }
    fn align(&mut self, n: usize) {
        let a = n.min(self.max_align);
        while !(self.buf.len() - 4).is_multiple_of(a) {
            self.buf.push(0);
        }
    }
    fn put<const N: usize>(&mut self, le: [u8; N]) -> &mut Self {
        self.align(N);
        let mut b = le;
        if self.be {
            b.reverse();
        }
        self.buf.extend(b);
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    fn i32(&mut self, v: i32) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.put(v.to_le_bytes())
    }
    fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + 1);
        self.buf.extend(s.as_bytes());
        self.buf.push(0);
        self
    }
}

const STAMPED: &str = "std_msgs/Header header\nfloat64[] position\nstring[] name\n\
    ================================================================================\n\
    MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
    ================================================================================\n\
    MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

fn plan(text: &str) -> Plan {
    Plan::from_text("test_msgs/msg/Stamped", text, Dialect::Ros2, Encoding::Cdr).unwrap()
}

fn stamped_value() -> Value {
    Value::Struct(vec![
        Value::Struct(vec![Value::Struct(vec![Value::Int(-3), Value::Int(7)]), Value::Str("tool0".into())]),
        Value::F64s(vec![0.5, -0.0]),
        Value::Strs(vec!["a".into(), "".into()]),
    ])
}

/// The body of `STAMPED` for a writer `w` (XCDR2 adds the DHEADER before `string[]`).
fn stamped(mut w: Cdr, dheader: bool) -> Vec<u8> {
    w.i32(-3).u32(7).string("tool0");
    w.u32(2).f64(0.5).f64(-0.0);
    if dheader {
        w.u32(4 + 6 + 2 + 5); // count, "a\0" with its length, "\0" with its length
    }
    w.u32(2).string("a").string("");
    w.buf
}

#[test]
fn xcdr1_little_and_big_endian_decode_the_same_value() {
    let p = plan(STAMPED);
    for id in [0x0001, 0x0000] {
        let v = p.decode(&stamped(Cdr::new(id), false)).unwrap();
        assert_eq!(v, stamped_value(), "representation {id:#06x}");
    }
    // XCDR1 aligns the float64 sequence to 8: the bytes differ from XCDR2's
    assert_ne!(stamped(Cdr::new(0x0001), false).len(), stamped(Cdr::new(0x0007), true).len());
}

#[test]
fn xcdr2_aligns_to_four_and_reads_the_dheader_of_a_string_sequence() {
    let p = plan(STAMPED);
    for id in [0x0007, 0x0006] {
        let v = p.decode(&stamped(Cdr::new(id), true)).unwrap();
        assert_eq!(v, stamped_value(), "representation {id:#06x}");
    }
}

#[test]
fn delimited_cdr2_reads_a_dheader_before_every_struct() {
    let text = "geometry_msgs/Point p\nuint8 flag\n================================================================================\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\n";
    let p = Plan::from_text("t/Outer", text, Dialect::Ros2, Encoding::Cdr).unwrap();
    let mut w = Cdr::new(0x0009);
    w.u32(4 + 4 + 16 + 1); // outer DHEADER
    w.u32(16); // point DHEADER
    w.f64(1.25).f64(-2.5).u8(1);
    let v = p.decode(&w.buf).unwrap();
    assert_eq!(v, Value::Struct(vec![Value::Struct(vec![Value::F64(1.25), Value::F64(-2.5)]), Value::Int(1)]));
}

#[test]
fn parameter_list_cdr_is_refused_by_name() {
    let p = plan(STAMPED);
    let e = p.decode(&[0, 0x0b, 0, 0, 1, 2, 3, 4]).unwrap_err();
    assert_eq!(e, DecodeError::Representation { id: 0x000b });
}

#[test]
fn ros1_time_duration_header_shorthand_fixed_arrays_and_byte_char() {
    let text = "Header header\nduration d\nint32[2] fixed\nbyte b\nchar c\nuint8[] raw\nbool ok\n\
        ================================================================================\n\
        MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n";
    let p = Plan::from_text("t/R1", text, Dialect::Ros1, Encoding::Ros1).unwrap();
    let mut b = vec![];
    b.extend(9u32.to_le_bytes());
    b.extend(1_700_000_000u32.to_le_bytes());
    b.extend(5u32.to_le_bytes());
    b.extend(2u32.to_le_bytes());
    b.extend(b"w1");
    b.extend((-2i32).to_le_bytes());
    b.extend((-500i32).to_le_bytes());
    b.extend(7i32.to_le_bytes());
    b.extend((-8i32).to_le_bytes());
    b.push(0xff); // byte = int8 in ROS 1
    b.push(0xff); // char = uint8
    b.extend(3u32.to_le_bytes());
    b.extend([1, 2, 3]);
    b.push(1);
    let v = p.decode(&b).unwrap();
    let header =
        Value::Struct(vec![Value::Int(9), Value::Time { sec: 1_700_000_000, nsec: 5 }, Value::Str("w1".into())]);
    assert_eq!(
        v,
        Value::Struct(vec![
            header,
            Value::Time { sec: -2, nsec: -500 },
            Value::Ints(vec![7, -8]),
            Value::Int(-1),
            Value::Int(255),
            Value::Bytes(vec![1, 2, 3]),
            Value::Bool(true),
        ])
    );
    assert_eq!(v.at(&p.path(&["header", "stamp"]).unwrap()).unwrap().as_time_ns(), Some(1_700_000_000_000_000_005));
    // nothing may follow the last field in ROS 1
    b.push(0);
    assert_eq!(p.decode(&b).unwrap_err(), DecodeError::Trailing { extra: 1 });
}

#[test]
fn short_payloads_huge_lengths_and_exceeded_bounds_are_errors_not_panics() {
    let p = plan(STAMPED);
    let full = stamped(Cdr::new(0x0001), false);
    for cut in 0..full.len() {
        assert!(p.decode(&full[..cut]).is_err(), "cut at {cut} decoded");
    }
    let mut w = Cdr::new(0x0001);
    w.i32(0).u32(0).string("").u32(u32::MAX);
    assert!(matches!(p.decode(&w.buf).unwrap_err(), DecodeError::Length { count: 4_294_967_295, .. }));
    let b = Plan::from_text("t/B", "int32[<=2] xs\nstring<=3 s", Dialect::Ros2, Encoding::Cdr).unwrap();
    let mut w = Cdr::new(0x0001);
    w.u32(3).i32(1).i32(2).i32(3).string("ok");
    assert!(matches!(b.decode(&w.buf).unwrap_err(), DecodeError::Bound { count: 3, bound: 2, .. }));
    let mut w = Cdr::new(0x0001);
    w.u32(1).i32(1).string("long");
    assert!(matches!(b.decode(&w.buf).unwrap_err(), DecodeError::Bound { count: 4, bound: 3, .. }));
}

#[test]
fn wstring_types_have_no_plan_and_say_why() {
    let e = Plan::from_text("t/W", "wstring name\nint32 x", Dialect::Ros2, Encoding::Cdr).unwrap_err();
    assert!(matches!(e, SchemaError::Unsupported { .. }), "{e}");
    assert!(e.to_string().contains("wstring"), "{e}");
    let e = Plan::from_text("t/M", "t/Missing m", Dialect::Ros2, Encoding::Cdr).unwrap_err();
    assert_eq!(e, SchemaError::Missing { ty: "t/M".into(), missing: "t/Missing".into() });
}

#[test]
fn json_names_every_field_and_writes_non_finite_floats_as_null() {
    let p = plan(STAMPED);
    let mut w = Cdr::new(0x0001);
    w.i32(1).u32(2).string("f").u32(2).f64(f64::NAN).f64(1.5).u32(0);
    let v = p.decode(&w.buf).unwrap();
    assert_eq!(
        p.to_json(&v).to_string(),
        r#"{"header":{"stamp":{"sec":1,"nanosec":2},"frame_id":"f"},"position":[null,1.5],"name":[]}"#
    );
}

/// A tiny deterministic generator (xorshift64*), so the damage tests need no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// `data` with a few bytes overwritten, inserted or removed.
fn mutate(rng: &mut Rng, data: &[u8]) -> Vec<u8> {
    let mut d = data.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(d.len() + 1);
        match rng.below(3) {
            0 if at < d.len() => d[at] = rng.next() as u8,
            1 => d.insert(at, rng.next() as u8),
            _ if at < d.len() => {
                d.remove(at);
            }
            _ => {}
        }
    }
    d
}

#[test]
fn mutated_payloads_never_panic() {
    let p = plan(STAMPED);
    let good = stamped(Cdr::new(0x0001), false);
    let mut rng = Rng(0x5eed);
    for _ in 0..20_000 {
        let _ = p.decode(&mutate(&mut rng, &good));
    }
}

/// A bag: header record, one chunk (`compression`) holding a connection and `n` messages.
fn bag(n: u32) -> Vec<u8> {
    fn field(name: &str, value: &[u8]) -> Vec<u8> {
        let mut f = ((name.len() + 1 + value.len()) as u32).to_le_bytes().to_vec();
        f.extend(name.as_bytes());
        f.push(b'=');
        f.extend(value);
        f
    }
    fn record(header: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
        let h: Vec<u8> = header.concat();
        let mut r = (h.len() as u32).to_le_bytes().to_vec();
        r.extend(h);
        r.extend((data.len() as u32).to_le_bytes());
        r.extend(data);
        r
    }
    let conn_data = [
        field("topic", b"/x"),
        field("type", b"std_msgs/Float64"),
        field("md5sum", b"*"),
        field("message_definition", b"float64 data"),
    ]
    .concat();
    let mut chunk =
        record(&[field("op", &[0x07]), field("conn", &0u32.to_le_bytes()), field("topic", b"/x")], &conn_data);
    for i in 0..n {
        let time = (u64::from(i) << 32) | 1_700_000_000;
        chunk.extend(record(
            &[field("op", &[0x02]), field("conn", &0u32.to_le_bytes()), field("time", &time.to_le_bytes())],
            &f64::from(i).to_le_bytes(),
        ));
    }
    let mut out = b"#ROSBAG V2.0\n".to_vec();
    let chunk_rec = record(
        &[field("op", &[0x05]), field("compression", b"none"), field("size", &(chunk.len() as u32).to_le_bytes())],
        &chunk,
    );
    let index_pos = (13 + 4096 + chunk_rec.len()) as u64;
    let head = [
        field("op", &[0x03]),
        field("index_pos", &index_pos.to_le_bytes()),
        field("conn_count", &1u32.to_le_bytes()),
        field("chunk_count", &1u32.to_le_bytes()),
    ];
    let hlen: usize = head.iter().map(Vec::len).sum();
    out.extend(record(&head, &vec![b' '; 4096 - 8 - hlen]));
    out.extend(chunk_rec);
    out
}

#[test]
fn a_hand_built_bag_reads_and_mutated_or_cut_bags_never_panic() {
    let good = bag(5);
    let mut got = vec![];
    let r = rosmsg::bag::read_bag(&good[..], |rosmsg::bag::BagItem::Message { conn, time_ns, data }| {
        got.push((conn.topic.clone(), time_ns, data.to_vec()));
    });
    assert_eq!((r.problems.len(), r.chunks, r.unindexed), (0, 1, false), "{r:?}");
    assert_eq!(got.len(), 5);
    assert_eq!(got[3], ("/x".to_string(), 1_700_000_000_000_000_003, 3f64.to_le_bytes().to_vec()));
    for cut in [0, 12, 13, 100, 4108, 4109, 4200, good.len() - 1] {
        let mut n = 0;
        let r = rosmsg::bag::read_bag(&good[..cut], |_| n += 1);
        assert!(r.truncated && n == 0, "cut at {cut}: {r:?}, {n} messages");
    }
    let mut rng = Rng(0xba9);
    for _ in 0..5_000 {
        let _ = rosmsg::bag::read_bag(&mutate(&mut rng, &good)[..], |_| {});
    }
}

#[test]
fn random_definition_text_never_panics() {
    let text = STAMPED.as_bytes();
    let mut rng = Rng(0x7e57);
    for _ in 0..5_000 {
        let t = mutate(&mut rng, text);
        let _ = Plan::from_text("t/msg/T", &String::from_utf8_lossy(&t), Dialect::Ros2, Encoding::Cdr);
        let _ = Plan::from_text("t/T", &String::from_utf8_lossy(&t), Dialect::Ros1, Encoding::Ros1);
    }
}
