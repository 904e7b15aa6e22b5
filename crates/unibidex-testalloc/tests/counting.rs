//! The allocator counts what the calling thread allocates, and nothing else.

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

#[test]
fn counts_this_threads_allocations_only() {
    let (v, n) = unibidex_testalloc::count(|| std::hint::black_box(vec![1u8; 16]));
    assert_eq!(n, 1);
    let (_, n) = unibidex_testalloc::count(|| {
        let mut v = v;
        v.extend_from_slice(&[0; 4096]);
        std::hint::black_box(v)
    });
    assert_eq!(n, 1, "a reallocation counts");
    let (_, n) = unibidex_testalloc::count(|| std::hint::black_box(1 + 1));
    assert_eq!(n, 0);
    let total = unibidex_testalloc::total();
    let (made, n) = unibidex_testalloc::count(|| {
        std::thread::spawn(|| {
            let mut made = 0;
            for _ in 0..1000 {
                std::hint::black_box(vec![0u8; 64]);
                made += 1;
            }
            made
        })
        .join()
    });
    assert_eq!(made.ok(), Some(1000));
    assert!(unibidex_testalloc::total() >= total + 1000);
    // Spawning allocates on this thread; the other thread's thousand vectors are not counted.
    assert!(n < 1000, "{n}");
}
