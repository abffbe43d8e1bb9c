/**
 * What npm run bench:scale samples while an ingest runs: the memory of the whole process tree (the CLI's
 * launcher, the command it re-executes, any child of theirs; worker threads are part of their process) and
 * the disk the store's folder takes (spill files and the dataset being written).
 */
import fs from 'node:fs';
import path from 'node:path';

/** `Vm…` fields of /proc/<pid>/status in bytes (undefined once the process is gone). */
function status(pid: number): { rss: number; hwm: number } | undefined {
  try {
    const s = fs.readFileSync(`/proc/${pid}/status`, 'utf8');
    const kb = (k: string): number => Number(new RegExp(`^${k}:\\s+(\\d+) kB`, 'm').exec(s)?.[1] ?? 0) * 1024;
    return { rss: kb('VmRSS'), hwm: kb('VmHWM') };
  } catch {
    return undefined;
  }
}

/** User + system CPU seconds of a process so far, its threads included (undefined once it is gone). */
function cpuSeconds(pid: number): number | undefined {
  try {
    const stat = fs.readFileSync(`/proc/${pid}/stat`, 'utf8');
    const f = stat.slice(stat.lastIndexOf(')') + 2).split(' ');
    // fields 14 and 15 of stat (utime, stime), in clock ticks (100 per second on Linux)
    return (Number(f[11]) + Number(f[12])) / 100;
  } catch {
    return undefined;
  }
}

/** The process and all its descendants (from the parent ids in /proc/<pid>/stat). */
export function processTree(root: number): number[] {
  const children = new Map<number, number[]>();
  for (const name of fs.readdirSync('/proc')) {
    if (!/^\d+$/.test(name)) continue;
    try {
      const stat = fs.readFileSync(`/proc/${name}/stat`, 'utf8');
      // the command name may hold spaces and parentheses: the fields after its closing one
      const ppid = Number(stat.slice(stat.lastIndexOf(')') + 2).split(' ')[1]);
      const list = children.get(ppid) ?? [];
      list.push(Number(name));
      children.set(ppid, list);
    } catch { /* gone meanwhile */ }
  }
  const out: number[] = [];
  const todo = [root];
  while (todo.length) {
    const p = todo.pop()!;
    out.push(p);
    todo.push(...(children.get(p) ?? []));
  }
  return out;
}

/** Bytes a folder takes on disk (allocated blocks), 0 when it does not exist. */
export function diskUsage(dir: string): number {
  let total = 0;
  let entries: fs.Dirent[];
  try {
    entries = fs.readdirSync(dir, { withFileTypes: true });
  } catch {
    return 0;
  }
  for (const e of entries) {
    const p = path.join(dir, e.name);
    try {
      if (e.isDirectory()) total += diskUsage(p);
      else total += fs.lstatSync(p).blocks * 512;
    } catch { /* removed meanwhile (spill files go as chunks are built) */ }
  }
  return total;
}

export interface Peaks {
  /** Largest sum of the tree's resident sets seen at one sample. */
  treeRss: number;
  /** Largest VmHWM of any process of the tree (the kernel's own peak, between samples too). */
  processHwm: number;
  /** Largest size of the store's work folder (tmp/: spill files, roots, the dataset being written). */
  work: number;
  /** Largest size of the whole store folder. */
  store: number;
  /** CPU seconds of the tree's processes (each process's last sample: up to one interval of its end is missed). */
  cpu: number;
  /** [seconds since the sampling started, CPU seconds so far] once a second: the CPU of each phase. */
  cpuSeries: [number, number][];
}

/** Samples the tree's memory every `memoryMs` and the store's folders every `diskMs` until stopped. */
export function startSampling(root: number, storeDir: string, memoryMs = 200, diskMs = 2000): { stop(): Peaks } {
  const t0 = performance.now();
  const peaks: Peaks = { treeRss: 0, processHwm: 0, work: 0, store: 0, cpu: 0, cpuSeries: [] };
  const cpu = new Map<number, number>();
  const memory = (): void => {
    let sum = 0;
    for (const pid of processTree(root)) {
      const s = status(pid);
      if (!s) continue;
      const c = cpuSeconds(pid);
      if (c !== undefined) cpu.set(pid, c);
      sum += s.rss;
      peaks.processHwm = Math.max(peaks.processHwm, s.hwm);
    }
    peaks.treeRss = Math.max(peaks.treeRss, sum);
    peaks.cpu = [...cpu.values()].reduce((t, c) => t + c, 0);
    const t = (performance.now() - t0) / 1000;
    const last = peaks.cpuSeries[peaks.cpuSeries.length - 1];
    if (!last || t - last[0] >= 1) peaks.cpuSeries.push([t, peaks.cpu]);
  };
  const disk = (): void => {
    peaks.work = Math.max(peaks.work, diskUsage(path.join(storeDir, 'tmp')));
    peaks.store = Math.max(peaks.store, diskUsage(storeDir));
  };
  const a = setInterval(memory, memoryMs);
  const b = setInterval(disk, diskMs);
  return {
    stop() {
      clearInterval(a);
      clearInterval(b);
      memory();
      disk();
      return peaks;
    },
  };
}

/** CPU seconds between two moments of a series (linear between its samples). */
export function cpuBetween(series: [number, number][], from: number, to: number): number {
  const at = (t: number): number => {
    if (!series.length) return 0;
    let i = 0;
    while (i + 1 < series.length && series[i + 1]![0] < t) i++;
    const [t0, c0] = series[i]!, [t1, c1] = series[Math.min(i + 1, series.length - 1)]!;
    return t1 > t0 ? c0 + ((c1 - c0) * Math.min(1, Math.max(0, (t - t0) / (t1 - t0)))) : c0;
  };
  return at(to) - at(from);
}
