/**
 * The S3 client of every S3BlobStore (path-style, the checksums S3-compatible servers accept, bounded retries
 * and timeouts), its credentials from the agreed configuration, and the one translation of SDK failures into
 * one-line messages (name, HTTP status, first line of the message: never an SDK stack).
 */
import type { S3ClientConfig } from '@aws-sdk/client-s3';

/** The SDK module. Imported on first use: loading it costs a process ~0.3 s (measured here), which the embedded
 * default (no S3 configured), and every importer of this package for its types and LocalBlobStore, must not pay. */
export type S3Sdk = typeof import('@aws-sdk/client-s3');
let sdkP: Promise<S3Sdk> | null = null;
export const loadSdk = (): Promise<S3Sdk> => (sdkP ??= import('@aws-sdk/client-s3'));

// The project runs on Node 20 on purpose; the SDK's notice that its 2027 releases need Node 22 is noise on every
// process start (and in every test's output). Only the notice is switched off, never an error.
process.env.AWS_SDK_JS_NODE_VERSION_SUPPORT_WARNING_DISABLED ??= 'true';

export interface S3Credentials {
  accessKeyId: string;
  secretAccessKey: string;
  sessionToken?: string;
}

/** The credentials of the agreed configuration: explicit, else the standard AWS environment variables. */
export function credentialsFromEnv(where: string): S3Credentials | undefined {
  const id = process.env.AWS_ACCESS_KEY_ID;
  const secret = process.env.AWS_SECRET_ACCESS_KEY;
  if (id && secret) return { accessKeyId: id, secretAccessKey: secret, sessionToken: process.env.AWS_SESSION_TOKEN || undefined };
  if (process.env.AWS_PROFILE) return undefined; // the SDK's default chain reads the profile
  throw new Error(`storage ${where}: no S3 credentials: set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY (or AWS_PROFILE)`);
}

export function clientConfig(o: { endpoint?: string; region?: string; credentials?: S3Credentials }): S3ClientConfig {
  const config: S3ClientConfig = {
    region: o.region ?? 'us-east-1',
    endpoint: o.endpoint,
    forcePathStyle: true,
    credentials: o.credentials,
    // S3-compatible servers do not all know the SDK's newer default checksums (CRC32 trailers); MD5/CRC only
    // where the operation requires one (DeleteObjects) works on AWS and SeaweedFS alike.
    requestChecksumCalculation: 'WHEN_REQUIRED',
    responseChecksumValidation: 'WHEN_REQUIRED',
    maxAttempts: 3,
    requestHandler: { connectionTimeout: 5000, requestTimeout: 120_000 },
  };
  return config;
}

interface SdkError {
  name?: string;
  message?: string;
  code?: string;
  Code?: string;
  $metadata?: { httpStatusCode?: number };
}

export const statusOf = (e: unknown): number | undefined => (e as SdkError)?.$metadata?.httpStatusCode;
export const nameOf = (e: unknown): string => (e as SdkError)?.name ?? (e as SdkError)?.Code ?? 'Error';
export const isNotFound = (e: unknown): boolean => {
  const n = nameOf(e);
  return n === 'NoSuchKey' || n === 'NotFound' || (statusOf(e) === 404 && n !== 'NoSuchBucket' && n !== 'NoSuchUpload');
};
export const describe = (e: unknown): string => {
  const err = e as SdkError;
  const status = statusOf(e);
  const msg = (err?.message || err?.code || String(e)).split('\n')[0];
  return `${nameOf(e)}${status ? ` (HTTP ${status})` : ''}: ${msg}`;
};

/** The buckets an endpoint lists with these credentials (the SeaweedFS service's readiness check). */
export async function listBuckets(o: { endpoint: string; region?: string; credentials: S3Credentials }): Promise<string[]> {
  const m = await loadSdk();
  const client = new m.S3Client(clientConfig({ ...o, region: o.region ?? 'us-east-1' }));
  try {
    const r = await client.send(new m.ListBucketsCommand({}));
    return (r.Buckets ?? []).map((b) => b.Name ?? '');
  } catch (e) {
    throw new Error(`S3 ListBuckets at ${o.endpoint} failed: ${describe(e)}`);
  } finally {
    client.destroy();
  }
}
