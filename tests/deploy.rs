//! The deployment files, checked without a Docker engine: `docker/docker-compose.yml`
//! parsed as YAML and `docker/Dockerfile` read as text must agree with each other and with
//! the service (its port, its data dir, its health endpoint), and the metrics file, the
//! Prometheus configuration and `.env.example` with them. `docker compose config` on the
//! files is an ignored test (it needs compose v2): `cargo test --test deploy -- --ignored`
//! runs it, and fails when compose is missing. `docker/test-compose.sh` builds and runs
//! the deployment for real.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use fusion_nav::cli::healthcheck::{self, HttpUrl};
use yaml_rust2::{Yaml, YamlLoader};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One Dockerfile instruction: upper-case keyword and its argument text.
#[derive(Debug)]
struct Instruction {
    keyword: String,
    args: String,
}

/// A build stage: its `FROM` line and instructions.
#[derive(Debug)]
struct Stage {
    from: String,
    instructions: Vec<Instruction>,
}

impl Stage {
    fn all(&self, keyword: &str) -> impl Iterator<Item = &str> {
        self.instructions.iter().filter(move |i| i.keyword == keyword).map(|i| i.args.as_str())
    }

    fn last(&self, keyword: &str) -> Option<&str> {
        self.all(keyword).last()
    }

    /// `ENV` values, `K=V` pairs (values without spaces, as this Dockerfile writes them).
    fn env(&self) -> BTreeMap<String, String> {
        self.all("ENV")
            .flat_map(|args| args.split_whitespace())
            .filter_map(|pair| pair.split_once('='))
            .map(|(k, v)| (k.to_owned(), v.trim_matches('"').to_owned()))
            .collect()
    }
}

/// Splits a Dockerfile into stages, joining continued lines and dropping comments.
fn parse_dockerfile(text: &str) -> Vec<Stage> {
    let mut logical = Vec::new();
    let mut current = String::new();
    for line in text.lines() {
        let trimmed = line.trim();
        if trimmed.starts_with('#') || (trimmed.is_empty() && current.is_empty()) {
            continue;
        }
        if let Some(head) = trimmed.strip_suffix('\\') {
            current.push_str(head);
            current.push(' ');
        } else {
            current.push_str(trimmed);
            logical.push(std::mem::take(&mut current));
        }
    }
    let mut stages: Vec<Stage> = Vec::new();
    for line in logical {
        let (keyword, args) = line.split_once(char::is_whitespace).unwrap_or((&line, ""));
        let instruction = Instruction { keyword: keyword.to_uppercase(), args: args.trim().to_owned() };
        if instruction.keyword == "FROM" {
            stages.push(Stage { from: instruction.args, instructions: Vec::new() });
        } else if let Some(stage) = stages.last_mut() {
            stage.instructions.push(instruction);
        }
    }
    stages
}

/// The JSON-array (exec) form of an instruction's arguments.
fn exec_form(args: &str) -> Vec<String> {
    let value: serde_json::Value = serde_json::from_str(args).unwrap_or_else(|e| panic!("`{args}`: {e}"));
    value.as_array().expect("exec form").iter().map(|v| v.as_str().expect("string").to_owned()).collect()
}

fn compose() -> Yaml {
    let text = read(&repo().join("docker/docker-compose.yml"));
    let mut docs = YamlLoader::load_from_str(&text).expect("docker-compose.yml is YAML");
    assert_eq!(docs.len(), 1, "one YAML document");
    docs.remove(0)
}

/// The only service of the compose file.
fn service(compose: &Yaml) -> &Yaml {
    let services = compose["services"].as_hash().expect("services");
    assert_eq!(services.len(), 1, "one service");
    services.values().next().expect("service")
}

fn strings(list: &Yaml) -> Vec<String> {
    list.as_vec()
        .expect("a list")
        .iter()
        .map(|v| match v {
            Yaml::String(s) => s.clone(),
            Yaml::Integer(i) => i.to_string(),
            other => panic!("not a string: {other:?}"),
        })
        .collect()
}

/// The service's environment, map or list form; variables without a value are absent.
fn environment(service: &Yaml) -> BTreeMap<String, String> {
    let scalar = |v: &Yaml| match v {
        Yaml::String(s) => Some(s.clone()),
        Yaml::Integer(i) => Some(i.to_string()),
        Yaml::Real(r) => Some(r.clone()),
        Yaml::Boolean(b) => Some(b.to_string()),
        _ => None,
    };
    match &service["environment"] {
        Yaml::Hash(map) => {
            map.iter().filter_map(|(k, v)| Some((k.as_str()?.to_owned(), scalar(v)?))).collect()
        }
        Yaml::Array(_) => strings(&service["environment"])
            .iter()
            .filter_map(|kv| kv.split_once('='))
            .map(|(k, v)| (k.to_owned(), v.to_owned()))
            .collect(),
        other => panic!("environment: {other:?}"),
    }
}

fn runtime_stage() -> Stage {
    let stages = parse_dockerfile(&read(&repo().join("docker/Dockerfile")));
    assert!(stages.len() >= 2, "a multi-stage build");
    stages.into_iter().last().expect("a runtime stage")
}

#[test]
fn compose_builds_the_dockerfile_and_names_the_image() {
    let compose = compose();
    let service = service(&compose);
    let image = service["image"].as_str().expect("an explicit image name");
    assert!(!image.is_empty() && !image.contains(char::is_whitespace), "{image}");
    let context = repo().join("docker").join(service["build"]["context"].as_str().expect("build.context"));
    let dockerfile = service["build"]["dockerfile"].as_str().expect("build.dockerfile");
    assert_eq!(
        context.join(dockerfile).canonicalize().expect("the Dockerfile exists"),
        repo().join("docker/Dockerfile").canonicalize().expect("docker/Dockerfile")
    );
    assert!(context.join("Cargo.toml").is_file(), "the context is the repository root");
    assert!(context.join("maps").is_dir(), "the context holds the bundled maps");
}

#[test]
fn the_builder_uses_the_lock_file_and_caches_dependencies() {
    let stages = parse_dockerfile(&read(&repo().join("docker/Dockerfile")));
    let builder = &stages[0];
    let name = builder.from.rsplit_once(" AS ").expect("a named builder stage").1.trim();
    assert!(
        stages.last().expect("runtime").all("COPY").any(|c| c.contains(&format!("--from={name}"))),
        "the runtime copies from the builder"
    );
    let runs: Vec<&str> = builder.all("RUN").collect();
    let builds = runs.iter().filter(|r| r.contains("cargo build --release --locked")).count();
    assert!(builds >= 2, "a dependency layer and the real build: {runs:?}");
    let copies: Vec<&str> = builder.all("COPY").collect();
    let manifest = copies.iter().position(|c| c.contains("Cargo.lock")).expect("COPY Cargo.lock");
    let sources = copies.iter().position(|c| c.starts_with("src")).expect("COPY src");
    assert!(manifest < sources, "the manifest is copied before the sources: {copies:?}");
    // Every bench target Cargo.toml declares gets a stub, and so does every target given a
    // `path`: Cargo reads them all before it builds anything, so a missing one fails the
    // dependency build (and the real one, which copies only src/ and benches/).
    let manifest = read(&repo().join("Cargo.toml"));
    for line in manifest.lines().filter(|l| l.trim_start().starts_with("name = ")) {
        let name = line.split('"').nth(1).expect("quoted name");
        if repo().join(format!("benches/{name}.rs")).is_file() {
            assert!(runs.iter().any(|r| r.contains(&format!("benches/{name}.rs"))), "stub for bench {name}");
        }
    }
    let copied: Vec<&str> = copies.iter().filter_map(|c| c.split_whitespace().next()).collect();
    for line in manifest.lines().filter(|l| l.trim_start().starts_with("path = ")) {
        let path = line.split('"').nth(1).expect("quoted path");
        let top = path.split('/').next().expect("a path");
        assert!(
            copied.contains(&top) || runs.iter().any(|r| r.contains(&format!("> {path}"))),
            "target path {path}: neither copied nor stubbed"
        );
    }
    let stub_run = runs.iter().find(|r| r.contains("cargo build")).expect("the dependency build");
    // Tests and examples declared without a `path` (to give them a required feature) are read
    // from tests/NAME.rs and examples/NAME.rs: the dependency build stubs every one it names.
    for section in ["test", "example"] {
        if manifest.contains(&format!("[[{section}]]")) {
            assert!(
                stub_run.contains(&format!(r"\[\[{section}\]\]")),
                "the dependency build stubs every [[{section}]] of Cargo.toml"
            );
        }
    }
    let removed = stub_run.rsplit_once("rm -rf").map_or("", |(_, r)| r);
    for line in manifest.lines().filter(|l| l.trim_start().starts_with("path = ")) {
        let path = line.split('"').nth(1).expect("quoted path");
        let top = path.split('/').next().expect("a path");
        if !copied.contains(&top) {
            assert!(
                !removed.split_whitespace().any(|r| r == top),
                "the stub {path} is removed before the real build"
            );
        }
    }
    // No `# syntax=` line: BuildKit would fetch that frontend from a registry at every
    // build, which fails offline; the built-in frontend reads this Dockerfile.
    let text = read(&repo().join("docker/Dockerfile"));
    assert!(!text.lines().any(|l| l.trim_start().starts_with("# syntax=")), "a # syntax= directive");
    let ignore = read(&repo().join(".dockerignore"));
    for entry in ["target/", "data/", "**/.env"] {
        assert!(ignore.lines().any(|l| l.trim() == entry), ".dockerignore lists {entry}");
    }
}

#[test]
fn the_runtime_is_non_root_with_a_healthcheck_and_the_maps() {
    let runtime = runtime_stage();
    let user = runtime.last("USER").expect("the runtime stage sets USER");
    let name = user.split(':').next().expect("user");
    assert!(!["root", "0", ""].contains(&name), "USER {user}");
    let healthcheck = runtime.last("HEALTHCHECK").expect("a HEALTHCHECK");
    let cmd = healthcheck.split_once("CMD").expect("HEALTHCHECK ... CMD").1.trim();
    let cmd = exec_form(cmd);
    let entrypoint = exec_form(runtime.last("ENTRYPOINT").expect("ENTRYPOINT"));
    assert_eq!(cmd[0], entrypoint[0], "the healthcheck runs the service's binary");
    assert_eq!(cmd[1], "healthcheck");
    assert!(
        runtime.all("COPY").any(|c| c.contains("--from=") && c.ends_with(entrypoint[0].as_str())),
        "the binary is copied from the builder to {}",
        entrypoint[0]
    );
    let env = runtime.env();
    let maps_dir = env.get("FUSION_NAV_MAPS_DIR").expect("FUSION_NAV_MAPS_DIR");
    assert!(
        runtime
            .all("COPY")
            .any(|c| c.split_whitespace().rev().take(2).collect::<Vec<_>>() == [maps_dir.as_str(), "maps"]),
        "maps/ is copied to {maps_dir}"
    );
    // Without --url the probe follows FUSION_NAV_ADDR.
    let addr = env.get("FUSION_NAV_ADDR").expect("FUSION_NAV_ADDR");
    let url = fusion_nav::cli::healthcheck::url_for_addr(addr).expect("an address");
    assert_eq!(HttpUrl::parse(&url).expect("url").host, "127.0.0.1");
}

#[test]
fn ports_agree_between_compose_the_environment_and_expose() {
    let compose = compose();
    let service = service(&compose);
    let runtime = runtime_stage();
    let compose_addr: SocketAddr =
        environment(service)["FUSION_NAV_ADDR"].parse().expect("compose FUSION_NAV_ADDR");
    let image_addr: SocketAddr =
        runtime.env()["FUSION_NAV_ADDR"].parse().expect("Dockerfile FUSION_NAV_ADDR");
    assert!(compose_addr.ip().is_unspecified(), "the container listens on every interface");
    assert_eq!(compose_addr.port(), image_addr.port());
    let exposed: Vec<u16> = runtime
        .all("EXPOSE")
        .flat_map(|a| a.split_whitespace())
        .map(|p| p.trim_end_matches("/tcp").parse().expect("port"))
        .collect();
    assert!(exposed.contains(&compose_addr.port()), "EXPOSE {exposed:?}");
    let ports = strings(&service["ports"]);
    let container_ports: Vec<u16> =
        ports.iter().map(|p| p.rsplit(':').next().expect("port").parse().expect("container port")).collect();
    assert!(container_ports.contains(&compose_addr.port()), "ports {ports:?}");
}

#[test]
fn the_data_dir_is_a_named_volume() {
    let compose = compose();
    let service = service(&compose);
    let runtime = runtime_stage();
    let env = environment(service);
    let data_dir = env.get("FUSION_NAV_DATA_DIR").expect("compose FUSION_NAV_DATA_DIR");
    assert_eq!(Some(data_dir), runtime.env().get("FUSION_NAV_DATA_DIR"));
    let declared = compose["volumes"].as_hash().expect("top-level volumes");
    let mounted = strings(&service["volumes"]).into_iter().find_map(|v| {
        let (source, target) = v.split_once(':')?;
        (target.split(':').next() == Some(data_dir.as_str())).then(|| source.to_owned())
    });
    let source = mounted.expect("a volume mounted at the data dir");
    assert!(declared.contains_key(&Yaml::String(source.clone())), "{source} is a named volume");
    assert!(runtime.all("VOLUME").any(|v| v.split_whitespace().any(|p| p == data_dir)), "VOLUME {data_dir}");
    // Variables without a value in compose are passed through from the shell, never set empty.
    assert!(!env.contains_key("FUSION_NAV_API_TOKEN"), "an empty token would be a token");
}

#[test]
fn the_compose_healthcheck_probes_the_service_port() {
    let compose = compose();
    let service = service(&compose);
    let test = strings(&service["healthcheck"]["test"]);
    assert_eq!(test[0], "CMD", "exec form: the runtime image has no shell");
    let runtime = runtime_stage();
    let entrypoint = exec_form(runtime.last("ENTRYPOINT").expect("ENTRYPOINT"));
    assert_eq!(test[1], entrypoint[0]);
    assert_eq!(test[2], "healthcheck");
    let url = test.iter().skip_while(|a| *a != "--url").nth(1).expect("--url");
    let url = HttpUrl::parse(url).expect("an http URL");
    let addr: SocketAddr = environment(service)["FUSION_NAV_ADDR"].parse().expect("FUSION_NAV_ADDR");
    assert_eq!(url.port, addr.port());
    assert_eq!(url.host, "127.0.0.1");
    assert_eq!(url.path, "/healthz");
}

/// Needs compose v2 (`docker compose`): ignored by a plain `cargo test`, so that a machine
/// without Docker reports it as ignored rather than passed; CI runs it with `--ignored`.
#[test]
#[ignore = "needs docker compose v2: cargo test --test deploy -- --ignored"]
fn docker_compose_config_accepts_the_files() {
    let plugin = std::process::Command::new("docker").args(["compose", "version"]).output();
    assert!(
        plugin.is_ok_and(|o| o.status.success()),
        "the docker compose (v2) plugin is not installed: `docker compose config` cannot run"
    );
    for files in [
        &["docker/docker-compose.yml"][..],
        &["docker/docker-compose.yml", "docker/docker-compose.metrics.yml"],
    ] {
        let mut args = vec!["compose"];
        for file in files {
            args.extend(["-f", file]);
        }
        args.extend(["config", "--quiet"]);
        let output = std::process::Command::new("docker")
            .args(&args)
            .env_remove("FUSION_NAV_API_TOKEN")
            .current_dir(repo())
            .output()
            .expect("docker compose runs");
        assert!(output.status.success(), "{files:?}: {}", String::from_utf8_lossy(&output.stderr));
    }
}

/// `${VAR}` and `${VAR:-default}` references in a compose file.
fn interpolated(text: &str) -> Vec<String> {
    text.split("${")
        .skip(1)
        .filter_map(|rest| rest.split(['}', ':', '-']).next())
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_compose_file_limits_resources_and_documents_every_variable() {
    let compose = compose();
    let limits = &service(&compose)["deploy"]["resources"]["limits"];
    assert!(limits["cpus"].as_str().is_some_and(|c| !c.is_empty()), "deploy.resources.limits.cpus");
    assert!(limits["memory"].as_str().is_some_and(|m| !m.is_empty()), "deploy.resources.limits.memory");
    assert_eq!(compose["name"].as_str(), Some("fusion-nav"), "a fixed project name");
    let example = read(&repo().join("docker/.env.example"));
    let documented: Vec<&str> = example
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_once('='))
        .map(|(k, _)| k)
        .collect();
    assert!(documented.contains(&"FUSION_NAV_API_TOKEN"), ".env.example shows the token");
    for file in ["docker/docker-compose.yml", "docker/docker-compose.metrics.yml"] {
        for var in interpolated(&read(&repo().join(file))) {
            assert!(documented.contains(&var.as_str()), "{file} uses ${{{var}}}: not in .env.example");
        }
    }
    let ignored = read(&repo().join(".gitignore"));
    assert!(ignored.lines().any(|l| l.trim() == "/docker/.env"), ".gitignore keeps docker/.env out of git");
}

#[test]
fn prometheus_scrapes_the_service_port_and_metrics_path() {
    let text = read(&repo().join("docker/docker-compose.metrics.yml"));
    let metrics = YamlLoader::load_from_str(&text).expect("YAML").remove(0);
    let compose = compose();
    let (name, _) = compose["services"].as_hash().expect("services").iter().next().expect("service");
    let name = name.as_str().expect("service name");
    let prometheus = &metrics["services"]["prometheus"];
    assert!(prometheus["image"].as_str().is_some_and(|i| i.contains("prometheus")), "a Prometheus image");
    assert_eq!(prometheus["depends_on"][name]["condition"].as_str(), Some("service_healthy"));
    let config_mount = strings(&prometheus["volumes"])
        .into_iter()
        .find(|v| v.contains(":/etc/prometheus/prometheus.yml"))
        .expect("prometheus.yml mounted");
    let source = config_mount.split(':').next().expect("source");
    let config = read(&repo().join("docker").join(source));
    let config = YamlLoader::load_from_str(&config).expect("prometheus.yml is YAML").remove(0);
    let job = &config["scrape_configs"][0];
    assert_eq!(job["metrics_path"].as_str(), Some("/metrics"));
    let port: SocketAddr =
        environment(service(&compose))["FUSION_NAV_ADDR"].parse().expect("FUSION_NAV_ADDR");
    assert_eq!(strings(&job["static_configs"][0]["targets"]), [format!("{name}:{}", port.port())]);
}

/// Starts the real service (test configuration, port 0 on loopback) on its own runtime.
fn spawn_service() -> (tokio::runtime::Runtime, fusion_nav::service::Server) {
    let runtime =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
    let server = runtime.block_on(async {
        let state =
            fusion_nav::service::AppState::new(fusion_nav::service::Config::for_tests()).expect("state");
        fusion_nav::service::start(state).await.expect("server starts")
    });
    (runtime, server)
}

#[test]
fn the_healthchecks_probe_an_endpoint_the_service_serves() {
    let (runtime, server) = spawn_service();
    let timeout = std::time::Duration::from_secs(5);
    // The compose file's URL, on the test server's port.
    let test = strings(&service(&compose())["healthcheck"]["test"]);
    let url = HttpUrl::parse(test.iter().skip_while(|a| *a != "--url").nth(1).expect("--url")).expect("url");
    let probed = format!("http://{}{}", server.addr(), url.path);
    assert_eq!(healthcheck::probe(&probed, timeout).expect("probe"), 200, "{probed}");
    // The Dockerfile's probe (no --url) follows FUSION_NAV_ADDR.
    let image_url = healthcheck::url_for_addr(&server.addr().to_string()).expect("url");
    assert_eq!(healthcheck::probe(&image_url, timeout).expect("probe"), 200, "{image_url}");
    // And a path the service does not serve is not healthy.
    let missing = format!("http://{}/healthz-nope", server.addr());
    assert_eq!(healthcheck::probe(&missing, timeout).expect("probe"), 404);
    server.shutdown();
    runtime.block_on(server.stopped()).expect("clean stop");
}
