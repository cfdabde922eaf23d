-- Requeues jobs whose lease ran out (their worker died or lost Redis),
-- unless a newer job for the same object is queued or the session has
-- gone; drops the queues of sessions whose gateway has gone.
-- ARGV: prefix. Returns how many jobs went back in the queue.
local P = ARGV[1]
local t = redis.call('TIME')
local now = tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
local function gateway_alive(s)
  return redis.call('EXISTS', P .. 'gateway:' .. math.floor(tonumber(s) / 4294967296)) == 1
end
local requeued = 0
local expired = redis.call('ZRANGEBYSCORE', P .. 'inflight', '-inf', now, 'LIMIT', 0, 256)
if #expired > 0 then redis.call('HINCRBY', P .. 'stats', 'expired', #expired) end
for _, lease in ipairs(expired) do
  local s, o = string.match(lease, '^(%d+):(%d+):')
  local payload = redis.call('HGET', P .. 'held', lease)
  local prio = redis.call('HGET', P .. 'heldprio', lease)
  local generation = redis.call('HGET', P .. 'leasedgen', lease)
  redis.call('HDEL', P .. 'leasedgen', lease)
  if redis.call('HGET', P .. 'leased', s .. ':' .. o) == lease then redis.call('HDEL', P .. 'leased', s .. ':' .. o) end
  redis.call('ZREM', P .. 'inflight', lease)
  redis.call('HDEL', P .. 'held', lease)
  redis.call('HDEL', P .. 'heldprio', lease)
  redis.call('HDEL', P .. 'holder', lease)
  local q = P .. 'q:' .. s
  if payload and redis.call('SISMEMBER', P .. 'live', s) == 1 and gateway_alive(s) and not redis.call('ZSCORE', q, o) then
    redis.call('ZADD', q, prio, o)
    redis.call('HSET', P .. 'job', s .. ':' .. o, payload)
    if generation then redis.call('HSET', P .. 'jobgen', s .. ':' .. o, generation) end
    if redis.call('SADD', P .. 'ringset', s) == 1 then redis.call('RPUSH', P .. 'ring', s) end
    redis.call('LPUSH', P .. 'wake', 1)
    requeued = requeued + 1
  end
end
if requeued > 0 then
  redis.call('HINCRBY', P .. 'stats', 'requeued', requeued)
  redis.call('LTRIM', P .. 'wake', 0, 63)
end
for _, s in ipairs(redis.call('SMEMBERS', P .. 'live')) do
  if not gateway_alive(s) then
    local q = P .. 'q:' .. s
    for _, o in ipairs(redis.call('ZRANGE', q, 0, -1)) do
      redis.call('HDEL', P .. 'job', s .. ':' .. o)
      redis.call('HDEL', P .. 'jobgen', s .. ':' .. o)
    end
    redis.call('DEL', q)
    redis.call('SREM', P .. 'live', s)
    redis.call('SREM', P .. 'ringset', s)
    redis.call('LREM', P .. 'ring', 0, s)
  end
end
return requeued
