//! Unit tests of the index: reuse, invalidation, damaged files.

use super::*;

fn age(path: &Path, secs: u64) {
    let t = SystemTime::now() - Duration::from_secs(secs);
    fs::File::open(path).unwrap().set_modified(t).unwrap();
}

fn header(path: &Path) -> io::Result<(PngFacts, Option<fs::Metadata>)> {
    let bytes = fs::read(path)?;
    let meta = fs::metadata(path).ok();
    Ok((PngFacts { width: bytes.len() as u32, height: 1, color: 0 }, meta))
}

#[test]
fn listings_and_facts_are_reused_only_while_unchanged() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("labels");
    fs::create_dir(&dir).unwrap();
    for n in ["a", "b"] {
        fs::write(dir.join(n), n.repeat(3)).unwrap();
        age(&dir.join(n), 60);
    }
    age(&dir, 60);
    {
        let s = Session::open(cache.path(), root.path());
        assert_eq!(s.list(&dir).unwrap().unwrap(), ["a", "b"]);
        assert_eq!(s.png_header(&dir.join("a"), false, header).unwrap().width, 3);
        assert_eq!(s.counts(), Counts { listings_read: 1, misses: 1, ..Default::default() });
    }
    let s = Session::open(cache.path(), root.path());
    assert_eq!(s.list(&dir).unwrap().unwrap(), ["a", "b"]);
    assert_eq!(s.png_header(&dir.join("a"), false, |_| Err::<(PngFacts, _), _>("read")).unwrap().width, 3);
    assert_eq!(s.counts(), Counts { listings_reused: 1, hits: 1, ..Default::default() });
    drop(s);
    // A new file changes the folder: listed again, the old file's facts checked by stat.
    fs::write(dir.join("c"), "c").unwrap();
    let s = Session::open(cache.path(), root.path());
    assert_eq!(s.list(&dir).unwrap().unwrap(), ["a", "b", "c"]);
    assert_eq!(s.png_header(&dir.join("a"), false, |_| Err::<(PngFacts, _), _>("read")).unwrap().width, 3);
    // Rewritten in place: another stamp, read again.
    fs::write(dir.join("a"), "aaaaa").unwrap();
    assert_eq!(s.png_header(&dir.join("a"), false, header).unwrap().width, 5);
    let c = s.counts();
    assert_eq!((c.listings_read, c.hits, c.misses), (1, 1, 1));
}

#[test]
fn hashes_are_always_checked_by_stat_and_fresh_files_are_not_recorded() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("labels");
    fs::create_dir(&dir).unwrap();
    let file = dir.join("a.png");
    fs::write(&file, "one").unwrap();
    age(&file, 60);
    age(&dir, 60);
    let hash = |p: &Path| -> io::Result<Option<[u8; 32]>> { Ok(Some(Sha256::digest(fs::read(p)?).into())) };
    {
        let s = Session::open(cache.path(), root.path());
        s.list(&dir).unwrap();
        s.sha256(&file, hash).unwrap();
    }
    // Same length, rewritten in place a minute later: the folder is unchanged, the stat sees it.
    fs::write(&file, "two").unwrap();
    age(&file, 30);
    let s = Session::open(cache.path(), root.path());
    s.list(&dir).unwrap();
    assert_eq!(s.sha256(&file, hash).unwrap(), hash(&file).unwrap());
    assert_eq!(s.counts().misses, 1);
    // A file changed just now is hashed every time until it settles.
    fs::write(&file, "three").unwrap();
    s.sha256(&file, hash).unwrap();
    s.sha256(&file, hash).unwrap();
    assert_eq!(s.counts().misses, 3);
}

#[test]
fn damaged_foreign_or_hostile_files_give_an_empty_index() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let file = file_for(cache.path(), root.path());
    fs::write(&file, b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\x01garbage").unwrap();
    let s = Session::open(cache.path(), root.path());
    assert!(s.read().data.folders.is_empty());
    drop(s);
    let root_text = root.path().canonicalize().unwrap().to_string_lossy().into_owned();
    let mut data = IndexData::empty(&root_text);
    data.folders.insert("labels".into(), FolderRecord::from_listing(0, 0, &["../../etc".to_owned()], None).unwrap());
    fs::write(&file, encode_checked(&data).unwrap()).unwrap();
    assert!(Session::open(cache.path(), root.path()).read().data.folders.is_empty(), "a name leaving its folder");
    data.folders.clear();
    data.root = "/elsewhere".into();
    fs::write(&file, encode_checked(&data).unwrap()).unwrap();
    let s = Session::open(cache.path(), root.path());
    assert_eq!(s.read().data.root, root_text, "another root's index is not used");
    drop(s);
    // Another spelling of the same folder uses (and keeps) the same index.
    data.root = root_text.clone();
    data.folders.insert("labels".into(), FolderRecord::default());
    fs::write(&file, encode_checked(&data).unwrap()).unwrap();
    let dotted = root.path().join(".").join("..").join(root.path().file_name().unwrap());
    assert_eq!(file_for(cache.path(), &dotted), file);
    assert_eq!(Session::open(cache.path(), &dotted).read().data.folders.len(), 1);
}

#[test]
fn any_damage_to_a_valid_index_file_gives_an_index_without_panicking() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("labels");
    fs::create_dir(&dir).unwrap();
    for n in 0..20 {
        fs::write(dir.join(format!("f{n}.png")), "x").unwrap();
    }
    let s = Session::open(cache.path(), root.path());
    s.list(&dir).unwrap();
    s.save().unwrap();
    let file = s.file().to_owned();
    drop(s);
    let good = fs::read(&file).unwrap();
    // Deterministic mutations: flipped bytes, cuts, huge lengths written over length prefixes.
    let mut seed = 0x9e37_79b9_u32;
    for k in 0..600 {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        let mut bad = good.clone();
        let at = seed as usize % bad.len();
        match k % 3 {
            0 => bad[at] ^= (seed >> 8) as u8 | 1,
            1 => bad.truncate(at),
            _ => bad.splice(at..at, [0xff, 0xff, 0xff, 0xff, 0x0f]).for_each(drop),
        }
        fs::write(&file, &bad).unwrap();
        let s = Session::open(cache.path(), root.path());
        // Whatever was decoded, listing answers from the folder or a usable record.
        let names = s.list(&dir).unwrap().unwrap();
        assert!(names.iter().all(|n| !n.contains('/')), "{k}");
    }
}

#[test]
fn colour_codes_round_trip() {
    use image::ColorType as C;
    for c in [C::L8, C::La8, C::Rgb8, C::Rgba8, C::L16, C::La16, C::Rgb16, C::Rgba16, C::Rgb32F, C::Rgba32F] {
        assert_eq!(color_of(color_code(c).unwrap()), Some(c));
    }
}

#[test]
fn derived_values_are_reused_while_every_input_is_unchanged() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let (rgb, thermal) = (root.path().join("rgb"), root.path().join("thermal"));
    for dir in [&rgb, &thermal] {
        fs::create_dir(dir).unwrap();
        fs::write(dir.join("f.png"), "one").unwrap();
        age(&dir.join("f.png"), 60);
        age(dir, 60);
    }
    let (t, c) = (thermal.join("f.png"), rgb.join("f.png"));
    let inputs = [t.as_path(), c.as_path()];
    let fail = || Err::<u32, &str>("computed again");
    {
        let s = Session::open(cache.path(), root.path());
        assert_eq!(s.derived(&inputs, "score", || Ok::<_, &str>(7u32)), Ok(7));
        assert_eq!(s.derived(&inputs, "score", fail), Ok(7), "reused in the session");
        assert_eq!(s.derived(&inputs, "other", || Ok::<_, &str>(8u32)), Ok(8), "another tag is its own value");
    }
    let s = Session::open(cache.path(), root.path());
    assert_eq!(s.derived(&inputs, "score", fail), Ok(7), "reused from the file");
    assert_eq!(s.derived(&inputs, "other", fail), Ok(8));
    assert_eq!(s.derived(&[c.as_path(), t.as_path()], "score", || Ok::<_, &str>(9u32)), Ok(9), "inputs in order");
    // The second input rewritten in place (same length, the folder's mtime unchanged).
    fs::write(&c, "two").unwrap();
    age(&c, 30);
    age(&rgb, 60);
    assert_eq!(s.derived(&inputs, "score", || Ok::<_, &str>(5u32)), Ok(5));
    assert_eq!(s.derived(&inputs, "score", fail), Ok(5));
    // A value of another type does not decode as this one: computed again, not misread.
    assert_eq!(s.derived(&inputs, "score", || Ok::<_, &str>(String::from("x"))), Ok("x".to_owned()));
    // Errors and inputs that changed just now are never recorded; a missing input computes.
    assert_eq!(s.derived(&inputs, "err", || Err::<u32, _>("bad")), Err("bad"));
    assert_eq!(s.derived(&inputs, "err", || Ok::<_, &str>(1u32)), Ok(1));
    fs::write(&t, "three").unwrap();
    assert_eq!(s.derived(&inputs, "score", || Ok::<_, &str>(3u32)), Ok(3));
    assert_eq!(s.derived(&inputs, "score", || Ok::<_, &str>(4u32)), Ok(4), "not settled: not recorded");
    let missing = root.path().join("rgb/none.png");
    assert_eq!(s.derived(&[t.as_path(), missing.as_path()], "score", || Ok::<_, &str>(6u32)), Ok(6));
    assert_eq!(s.derived(&[t.as_path(), missing.as_path()], "score", || Ok::<_, &str>(2u32)), Ok(2));
}

#[test]
fn a_file_keeps_a_bounded_number_of_derived_values() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("p");
    fs::create_dir(&dir).unwrap();
    let f = dir.join("f.png");
    fs::write(&f, "x").unwrap();
    age(&f, 60);
    let s = Session::open(cache.path(), root.path());
    for k in 0..10u32 {
        s.derived(&[f.as_path()], &format!("size-{k}"), || Ok::<_, ()>(k)).unwrap();
    }
    let recorded = s.derived.recorded("p", "f.png");
    assert_eq!(recorded.len(), derived::MAX_PER_FILE);
    assert_eq!(recorded.last().unwrap().tag, "size-9");
}

#[test]
fn damaged_files_never_give_wrong_values() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("thermal");
    fs::create_dir(&dir).unwrap();
    let files: Vec<PathBuf> = (0..8).map(|n| dir.join(format!("f{n}.png"))).collect();
    for (n, f) in files.iter().enumerate() {
        fs::write(f, "x".repeat(n + 1)).unwrap();
        age(f, 60);
    }
    age(&dir, 60);
    let value = |n: usize| n as u64 * 1_000_003;
    let s = Session::open(cache.path(), root.path());
    s.list(&dir).unwrap();
    for (n, f) in files.iter().enumerate() {
        s.png_header(f, false, header).unwrap();
        s.derived(&[f.as_path()], "v", || Ok::<_, ()>(value(n))).unwrap();
    }
    s.save().unwrap();
    let (index_file, derived_file) = (s.file().to_owned(), derived::file_beside(s.file()));
    drop(s);
    let good = (fs::read(&index_file).unwrap(), fs::read(&derived_file).unwrap());
    let mut seed = 0x2545_f491_u32;
    for k in 0..400 {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        let (target, original) = if k % 2 == 0 { (&index_file, &good.0) } else { (&derived_file, &good.1) };
        let mut bad = original.clone();
        let at = seed as usize % bad.len();
        match k % 3 {
            0 => bad[at] ^= (seed >> 8) as u8 | 1,
            1 => bad.truncate(at),
            _ => bad.splice(at..at, [0xff, 0xff, 0xff, 0x0f]).for_each(drop),
        }
        fs::write(target, &bad).unwrap();
        let s = Session::open(cache.path(), root.path());
        s.list(&dir).unwrap();
        for (n, f) in files.iter().enumerate() {
            // Every answer is the file's own, whether from the index or computed again.
            assert_eq!(s.png_header(f, false, header).unwrap().width, n as u32 + 1, "{k}");
            assert_eq!(s.derived(&[f.as_path()], "v", || Ok::<_, ()>(value(n))), Ok(value(n)), "{k}");
        }
        drop(s);
        fs::write(&index_file, &good.0).unwrap();
        fs::write(&derived_file, &good.1).unwrap();
    }
}

#[test]
fn a_lookup_decodes_only_its_own_folders_facts_and_others_are_saved_as_read() {
    let cache = tempfile::tempdir().unwrap();
    let root = tempfile::tempdir().unwrap();
    let dirs: Vec<PathBuf> = ["rgb", "labels"].iter().map(|d| root.path().join(d)).collect();
    for dir in &dirs {
        fs::create_dir(dir).unwrap();
        for n in 0..3 {
            fs::write(dir.join(format!("{n}.png")), "x".repeat(n + 1)).unwrap();
            age(&dir.join(format!("{n}.png")), 60);
        }
        age(dir, 60);
    }
    {
        let s = Session::open(cache.path(), root.path());
        for dir in &dirs {
            s.list(dir).unwrap();
            s.png_header(&dir.join("2.png"), false, header).unwrap();
        }
    }
    let s = Session::open(cache.path(), root.path());
    let decoded = |s: &Session| -> Vec<bool> {
        ["rgb", "labels"].iter().map(|d| s.read().data.folders[*d].facts().is_some()).collect()
    };
    assert_eq!(decoded(&s), [false, false], "opening decodes names only");
    assert_eq!(s.list(&dirs[0]).unwrap().unwrap(), ["0.png", "1.png", "2.png"]);
    assert_eq!(decoded(&s), [false, false], "listing decodes names only");
    assert_eq!(s.png_header(&dirs[1].join("2.png"), false, |_| Err::<(PngFacts, _), _>("read")).unwrap().width, 3);
    assert_eq!(decoded(&s), [false, true]);
    // A new fact in labels/ saves rgb/'s facts as they were read, and they still answer.
    s.png_header(&dirs[1].join("0.png"), false, header).unwrap();
    drop(s);
    let s = Session::open(cache.path(), root.path());
    s.list(&dirs[0]).unwrap();
    assert_eq!(s.png_header(&dirs[0].join("2.png"), false, |_| Err::<(PngFacts, _), _>("read")).unwrap().width, 3);
    assert_eq!(s.png_header(&dirs[1].join("0.png"), false, |_| Err::<(PngFacts, _), _>("read")).unwrap().width, 1);
}
